"""The analysed trials: the study's completed attempts, their recomputed tau, their steps.

Each function returns what it drops (:class:`~analysis.exclusions.Exclusion`) and what it
notes beside its result; :func:`analysis.pipeline.analyse` collects them in order.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc

from analysis.errors import DataError, ExclusionPolicyError
from analysis.exclusions import Exclusion, ExclusionPolicy
from analysis.ranking import ranks_from_rankings
from study.scoring import ranking_taus

TAU_TOLERANCE = 1e-9
ATTEMPT_KEYS = ["participant", "phase", "trial_index", "attempt"]


def analysed_trials(
    trials: pd.DataFrame, policy: ExclusionPolicy
) -> tuple[pd.DataFrame, list[Exclusion], list[str]]:
    """Study-phase, completed attempts with a recomputed ``tau``; every drop counted.

    Returns the trials, the exclusions (by rule) and the notes (a recorded tau that differs).
    """
    exclusions: list[Exclusion] = []
    notes: list[str] = []
    for participant, count in (
        trials[trials["phase"] != "study"].groupby("participant").size().items()
    ):
        exclusions.append(
            Exclusion("trial", str(participant), "training trial (by rule)", int(count))
        )
    study = trials[trials["phase"] == "study"]
    not_done = study[study["status"] != "completed"].groupby(["participant", "status"]).size()
    for participant, status, count in not_done.reset_index().to_numpy().tolist():
        exclusions.append(
            Exclusion("trial", str(participant), f"attempt {status} (by rule)", int(count))
        )
    done = study[study["status"] == "completed"].copy()
    done, unseen = _drop_not_seen_whole(done, policy)
    exclusions += unseen
    duplicated = done.duplicated(["participant", "trial_index"], keep=False)
    if duplicated.any():
        first = done[duplicated].iloc[0]
        raise DataError(
            f"participant {first['participant']}: trial {first['trial_index']} has more than one "
            "completed attempt; mark superseded attempts 'repeated'"
        )
    done["tau_recorded"] = done["tau"]
    done["tau"] = _recompute_tau(done)
    recorded = done["tau_recorded"].to_numpy(float)
    both = np.isfinite(recorded) & np.isfinite(done["tau"].to_numpy(float))
    differs = both & (np.abs(recorded - done["tau"].to_numpy(float)) > TAU_TOLERANCE)
    if differs.any():
        notes.append(
            f"{int(differs.sum())} trial(s) have a recorded tau that differs from the "
            "recomputed one; the recomputed tau is analysed"
        )
    constant = done[done["tau"].isna()]
    if len(constant) and policy.constant_ground_truth == "error":
        row = constant.iloc[0]
        raise ExclusionPolicyError(
            f"participant {row['participant']} trial {row['trial_index']} has a constant ground "
            "truth (no tau); set constant_ground_truth: drop to leave such trials out"
        )
    for participant, count in constant.groupby("participant").size().items():
        exclusions.append(
            Exclusion(
                "trial", str(participant), "constant ground truth: no tau (dropped)", int(count)
            )
        )
    return done.reset_index(drop=True), exclusions, notes


def _drop_not_seen_whole(
    done: pd.DataFrame, policy: ExclusionPolicy
) -> tuple[pd.DataFrame, list[Exclusion]]:
    """Completed trials whose drive or hold was not seen whole, dropped unless the policy keeps
    them; an unknown fraction (null, or a frame without the column) counts as seen whole."""
    if policy.not_seen_whole == "keep":
        return done, []
    partly = np.zeros(len(done), dtype=bool)
    for column in ("seen_drive_fraction", "seen_hold_fraction"):
        if column in done:
            partly |= done[column].to_numpy(float, na_value=np.nan) < 1.0
    reason = "drive or hold not seen whole: participant out of VR (dropped)"
    exclusions = [
        Exclusion("trial", str(participant), reason, int(count))
        for participant, count in done[partly].groupby("participant").size().items()
    ]
    return done[~partly], exclusions


def thin_cells_as_missing(
    cells: pd.DataFrame, min_trials: int
) -> tuple[pd.DataFrame, list[Exclusion]]:
    """Cells with fewer than ``min_trials`` scored trials get a missing tau (counted)."""
    exclusions: list[Exclusion] = []
    thin = cells["n_trials"] < min_trials
    for participant, count in cells[thin].groupby("participant").size().items():
        reason = f"cell(s) with fewer than {min_trials} scored trials"
        exclusions.append(Exclusion("ranking", str(participant), reason, int(count)))
    return cells.assign(tau=cells["tau"].where(~thin)), exclusions


def _recompute_tau(done: pd.DataFrame) -> np.ndarray:
    if done.empty:
        return np.array([], float)
    widths = done["object_ids"].map(len)
    lengths_ok = (done["ranking"].map(lambda r: r is not None and len(r)) == widths) & (
        done["importance"].map(lambda r: r is not None and len(r)) == widths
    )
    if not lengths_ok.all() or widths.nunique() != 1:
        row = done[~lengths_ok].iloc[0] if not lengths_ok.all() else done.iloc[0]
        raise DataError(
            f"participant {row['participant']} trial {row['trial_index']}: ranking and importance "
            "must list every object of the trial, and every trial the same number of objects"
        )
    ids = np.stack(list(done["object_ids"]))
    ranks = ranks_from_rankings(np.stack(list(done["ranking"])), ids)
    bad = np.isnan(ranks).any(axis=1)
    if bad.any():
        row = done[bad].iloc[0]
        raise DataError(
            f"participant {row['participant']} trial {row['trial_index']}: ranking "
            f"{list(row['ranking'])} is not a permutation of the objects {list(row['object_ids'])}"
        )
    return ranking_taus(ranks, np.stack(list(done["importance"])).astype(float))


def kept_steps(steps: pa.Table | None, kept: list[str]) -> pa.Table | None:
    if steps is None:
        return None
    return steps.filter(pc.is_in(steps.column("participant"), value_set=pa.array(kept)))


def analysed_steps(steps: pa.Table | None, trials: pd.DataFrame) -> pa.Table | None:
    """The recorded steps of the analysed attempts only."""
    if steps is None:
        return None
    analysed = _attempt_key([pa.array(trials[k]) for k in ATTEMPT_KEYS])
    keep = pc.is_in(_attempt_key([steps.column(k) for k in ATTEMPT_KEYS]), value_set=analysed)
    return steps.filter(keep)


def ground_truth_notes(trials: pd.DataFrame, steps: pa.Table) -> list[str]:
    """Compare each trial's recorded ground truth with the importance of its last recorded step."""
    if trials.empty or not steps.num_rows or "importance" not in steps.column_names:
        return []
    step_keys = _attempt_key([steps.column(k) for k in ATTEMPT_KEYS]).to_numpy(zero_copy_only=False)
    frame = pd.DataFrame({"key": step_keys, "step": steps.column("step").to_numpy()})
    last = frame.groupby("key", sort=False)["step"].idxmax()
    halt = steps.column("importance").take(pa.array(last.to_numpy())).combine_chunks()
    recorded = np.stack(list(trials["importance"])).astype(float)
    flat = halt.flatten().to_numpy().astype(float)
    if flat.size != len(halt) * recorded.shape[1]:
        return ["the steps' importance lists do not match the trials' object counts"]
    at_halt = flat.reshape(len(halt), recorded.shape[1])
    trial_keys = _attempt_key([pa.array(trials[k]) for k in ATTEMPT_KEYS]).to_numpy(
        zero_copy_only=False
    )
    position = pd.Index(last.index).get_indexer(trial_keys)
    found = position >= 0
    same = np.isclose(recorded[found], at_halt[position[found]], atol=1e-6).all(axis=1)
    notes = []
    if (~same).any():
        notes.append(
            f"{int((~same).sum())} trial(s) have a recorded ground truth that differs from the "
            "importance of their last recorded step; tau uses the recorded one"
        )
    if (~found).any():
        notes.append(f"{int((~found).sum())} analysed trial(s) have no recorded steps")
    return notes


def _attempt_key(columns: list[pa.Array | pa.ChunkedArray]) -> pa.Array | pa.ChunkedArray:
    """One string per row identifying the attempt (vectorised in Arrow, no Python per row)."""
    as_text = [pc.cast(c, pa.string()) for c in columns]
    return pc.binary_join_element_wise(*as_text, "\x1f")
