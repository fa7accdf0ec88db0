"""Calibrating the simulated participants offline: a study's numbers in-process, no sockets.

:func:`default_material` takes the trials from the scenario file
(:func:`material_from_scenarios`: each scenario's expected drive and ground
truth under the shipped policy) or, when there is none yet, rolls random
five-object scenes out with a policy (:func:`material_from_rollouts`).
:func:`simulate_numbers` runs N simulated participants through the
counterbalanced design on that material (the same :class:`TrialView` and
participant functions the virtual headset uses) and returns per-participant
cell means; :func:`summarise` reduces them to the paper's comparison numbers.
:func:`calibrate` bisects the two parameters that set the ranking scores
(judgement noise for tau without XAI, then perception noise for tau with XAI).

``python -m study.sim.calibrate [--write]`` prints the fit and, with
``--write``, stores the fitted values in ``participant.yaml``.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from study.nav.geometry import Pose, Scene
from study.nav.world import World
from study.protocol import Condition, Protocol, default_nav_settings, load_protocol
from study.scoring import ranking_tau, ranks_of
from study.sim.participant import (
    DEFAULT_MODEL_PATH,
    ParticipantModel,
    SimulatedParticipant,
    TrialView,
    load_model,
)

TARGETS = {"tau_xai": 0.52, "tau_no_xai": 0.42}
"""The paper's ranking means (``analysis.published``) the calibration aims at."""


@dataclass(frozen=True)
class TrialMaterial:
    """One scenario as driven: the scene, the drive, the ground truth and the halt scan's hits."""

    scenario_id: str
    scene: Scene
    path: tuple[Pose, ...]
    importance: tuple[float, ...]
    halt_hit_index: tuple[int, ...]

    def view(self, *, xai: bool, lidar: bool) -> TrialView:
        """What a participant sees in a condition showing ``xai`` / ``lidar``."""
        return TrialView.of(
            self.scene,
            self.path,
            halt_hit_index=self.halt_hit_index,
            outline_widths=self.importance if xai else None,
            lidar=lidar,
        )


def material_from_scenarios(path: str | Path | None = None) -> list[TrialMaterial]:
    """The 48 study scenarios of the scenario file with their expected drive."""
    from study.design import DEFAULT_SCENARIOS_PATH, load_scenarios

    scenarios = load_scenarios(path or DEFAULT_SCENARIOS_PATH)
    material = []
    for scenario in scenarios.study:
        expected = scenario.expected
        world = World(scenario.scene, default_nav_settings())
        scan = world.scan(expected.path[expected.halt_step])
        material.append(
            TrialMaterial(
                scenario.id,
                scenario.scene,
                tuple(expected.path),
                tuple(expected.importance),
                tuple(int(i) for i in scan.hit_index),
            )
        )
    return material


def material_from_rollouts(
    count: int, *, seed: int, protocol: Protocol | None = None, policy_dir: Path | None = None
) -> list[TrialMaterial]:
    """``count`` random five-object scenes driven by the policy (a seeded random actor if none)."""
    from study.nav.worlds import random_scene
    from study.policy.network import load_policy, random_actor
    from study.xai.live import Explainer
    from study.xai.rollout import rollout

    protocol = protocol or load_protocol()
    settings = protocol.nav
    if policy_dir is not None and (policy_dir / "actor.pt").is_file():
        actor = load_policy(policy_dir).actor
    else:
        actor = random_actor(seed, state_size=settings.state_size)
    explainer = Explainer(actor, settings, protocol.attribution)
    rng = np.random.default_rng(seed)
    material = []
    for i in range(count):
        scene = random_scene(rng, n_obstacles=protocol.design.objects_per_scenario)
        world = World(scene, settings)
        steps = list(rollout(explainer, world, protocol.timing.drive_steps, explain=True))
        last = steps[-1]
        assert last.explanation is not None and last.scan is not None
        material.append(
            TrialMaterial(
                f"r{i:03d}",
                scene,
                (scene.start, *(s.next_pose for s in steps)),
                tuple(float(v) for v in last.explanation.importance),
                tuple(int(v) for v in last.scan.hit_index),
            )
        )
    return material


def default_material(seed: int = 0) -> tuple[list[TrialMaterial], Schedule | None]:
    """The scenario file's material with the design's schedule if it exists, else 48 rollouts."""
    from study.design import DEFAULT_SCENARIOS_PATH, load_scenarios
    from study.policy.network import DEFAULT_POLICY_DIR

    if DEFAULT_SCENARIOS_PATH.is_file():
        material = material_from_scenarios(DEFAULT_SCENARIOS_PATH)
        scenarios = load_scenarios(DEFAULT_SCENARIOS_PATH)
        return material, design_schedule(material, scenarios, load_protocol())
    return material_from_rollouts(48, seed=seed, policy_dir=DEFAULT_POLICY_DIR), None


def trial_tau(
    ranking: Sequence[str], object_ids: Sequence[str], importance: Sequence[float]
) -> float:
    """Kendall's tau-b of a ranking against the importance (agreement = +1; NaN if constant)."""
    return ranking_tau(ranks_of(ranking, object_ids), importance)


@dataclass(frozen=True)
class Block:
    """One block of a simulated participant: its position, condition and trials in order."""

    position: int
    condition: Condition
    trials: tuple[TrialMaterial, ...]


Schedule = Callable[[int], Sequence[Block]]
"""Participant number -> that participant's blocks in session order."""


def latin_square_schedule(material: Sequence[TrialMaterial], protocol: Protocol) -> Schedule:
    """Material split in file order, one set per condition; ``p`` meets set ``(c + p) mod n``."""
    conditions = protocol.conditions
    per_set = len(material) // len(conditions)
    sets = [tuple(material[k * per_set : (k + 1) * per_set]) for k in range(len(conditions))]

    def blocks(p: int) -> list[Block]:
        return [
            Block(c + 1, condition, sets[(c + p) % len(conditions)])
            for c, condition in enumerate(conditions)
        ]

    return blocks


def design_schedule(
    material: Sequence[TrialMaterial], scenarios: Any, protocol: Protocol
) -> Schedule:
    """The study design's own plan (block order, Latin-square sets, shuffled trials), as served."""
    from study.design import participant_plan

    by_id = {m.scenario_id: m for m in material}
    names = tuple(c.name for c in protocol.conditions)

    def blocks(p: int) -> list[Block]:
        plan = participant_plan(p, scenarios, scenarios.seed, conditions=names)
        return [
            Block(
                b.position, protocol.condition(b.condition), tuple(by_id[i] for i in b.scenario_ids)
            )
            for b in plan.blocks
        ]

    return blocks


def simulate_numbers(
    model: ParticipantModel,
    material: Sequence[TrialMaterial],
    *,
    participants: int = 24,
    seed: int = 0,
    protocol: Protocol | None = None,
    schedule: Schedule | None = None,
) -> pd.DataFrame:
    """Per participant x condition: mean tau, SIPA, Q7 and Q8, as the analysis computes them.

    ``schedule`` gives each participant's blocks (default: a Latin square over
    ``material``); trials are numbered through the session as the server
    numbers them, so with :func:`design_schedule` the answers are exactly the
    ones the virtual headsets give in ``xvr simulate`` with the same seed.
    """
    protocol = protocol or load_protocol()
    schedule = schedule or latin_square_schedule(material, protocol)
    questionnaire = protocol.questionnaire
    sipa_items = next(s.items for s in questionnaire.scales if s.name == "SIPA")
    rows = []
    for p in range(1, participants + 1):
        person = SimulatedParticipant.create(model, seed=seed, number=p)
        trial_index = 0
        for block in schedule(p):
            condition = block.condition
            taus = []
            for trial in block.trials:
                trial_index += 1
                view = trial.view(xai=condition.xai, lidar=condition.lidar)
                answer = person.rank(view, phase="study", trial_index=trial_index, attempt=1)
                taus.append(trial_tau(answer.ranking, view.object_ids, trial.importance))
            answers = person.questionnaire(
                questionnaire, block=block.position, xai=condition.xai, lidar=condition.lidar
            )
            scored = {
                item: questionnaire.scale.reverse(a) if item in questionnaire.reverse_coded else a
                for item, a in answers.items()
            }
            rows.append(
                {
                    "participant": p,
                    "condition": condition.name,
                    "xai": condition.xai,
                    "lidar": condition.lidar,
                    "tau": float(np.nanmean(taus)),
                    "sipa": float(np.mean([scored[i] for i in sipa_items])),
                    "q7": float(scored["Q7"]),
                    "q8": float(scored["Q8"]),
                }
            )
    return pd.DataFrame(rows)


def summarise(cells: pd.DataFrame) -> dict[str, float]:
    """The paper's comparison numbers from per-participant cells (as in ``analysis.published``)."""
    by_xai = cells.groupby(["participant", "xai"])["tau"].mean().unstack()
    summary = {
        "tau_xai": float(by_xai[True].mean()),
        "tau_xai_sd": float(by_xai[True].std()),
        "tau_no_xai": float(by_xai[False].mean()),
        "tau_no_xai_sd": float(by_xai[False].std()),
    }
    for condition, sipa in cells.groupby("condition")["sipa"].mean().items():
        summary[f"sipa_{condition}"] = float(sipa)
    by_lidar = cells.groupby("lidar")["q8"].mean()
    summary["q8_lidar"], summary["q8_no_lidar"] = float(by_lidar[True]), float(by_lidar[False])
    return summary


def tau_anova(cells: pd.DataFrame) -> dict[str, float]:
    """F of XAI, Lidar and their interaction in the rmANOVA of the cell mean tau (pingouin)."""
    import pingouin as pg

    table = pg.rm_anova(data=cells, dv="tau", within=["xai", "lidar"], subject="participant")
    return {str(row.Source): float(row.F) for row in table.itertuples()}


def _bisect(function: Callable[[float], float], target: float, low: float, high: float) -> float:
    """The x in [low, high] where a decreasing ``function`` meets ``target`` (10 halvings)."""
    for _ in range(10):
        middle = (low + high) / 2
        if function(middle) > target:
            low = middle
        else:
            high = middle
    return (low + high) / 2


def calibrate(
    model: ParticipantModel,
    material: Sequence[TrialMaterial],
    *,
    participants: int = 24,
    seeds: Sequence[int] = (0, 1, 2),
    schedule: Schedule | None = None,
) -> ParticipantModel:
    """Fit decision_sd to tau without XAI, then xai_perception_sd to tau with XAI.

    Averages over ``seeds`` simulated studies so the fit is not one sample's luck.
    """

    def with_ranking(m: ParticipantModel, **changes: Any) -> ParticipantModel:
        return dataclasses.replace(m, ranking=dataclasses.replace(m.ranking, **changes))

    def mean_of(m: ParticipantModel, key: str) -> float:
        runs = [
            summarise(
                simulate_numbers(m, material, participants=participants, seed=s, schedule=schedule)
            )[key]
            for s in seeds
        ]
        return float(np.mean(runs))

    decision = _bisect(
        lambda sd: mean_of(with_ranking(model, decision_sd=sd), "tau_no_xai"),
        TARGETS["tau_no_xai"],
        0.05,
        5.0,
    )
    model = with_ranking(model, decision_sd=round(decision, 3))
    perception = _bisect(
        lambda sd: mean_of(with_ranking(model, xai_perception_sd=sd), "tau_xai"),
        TARGETS["tau_xai"],
        0.0,
        2.0,
    )
    return with_ranking(model, xai_perception_sd=round(perception, 3))


def write_ranking_values(path: Path, values: dict[str, float]) -> None:
    """Replace ``key: number`` lines in the model YAML, keeping its comments."""
    text = path.read_text(encoding="utf-8")
    for key, value in values.items():
        text, count = re.subn(
            rf"^(\s*{key}:\s*)[-0-9.eE]+", rf"\g<1>{value}", text, count=1, flags=re.M
        )
        if count != 1:
            raise KeyError(f"{path} has no line '{key}: <number>'")
    path.write_text(text, encoding="utf-8")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, default=DEFAULT_MODEL_PATH)
    parser.add_argument("--write", action="store_true", help="store the fit in the model file")
    args = parser.parse_args(argv)
    material, schedule = default_material()
    model = load_model(args.model)
    print("before:", _format(summarise(simulate_numbers(model, material, schedule=schedule))))
    fitted = calibrate(model, material, schedule=schedule)
    print(
        f"fitted: decision_sd={fitted.ranking.decision_sd} "
        f"xai_perception_sd={fitted.ranking.xai_perception_sd}"
    )
    after = summarise(simulate_numbers(fitted, material, schedule=schedule))
    print("after: ", _format(after))
    for key, target in TARGETS.items():
        if abs(after[key] - target) > 0.03:
            print(
                f"warning: {key} = {after[key]:.2f} cannot reach {target} with this material: "
                "the scene cues predict this policy's importance too weakly (or too well); "
                "revisit the heuristic weights in the model file"
            )
    for seed in range(5):
        cells = simulate_numbers(fitted, material, seed=seed, schedule=schedule)
        print(f"seed {seed}: tau rmANOVA F(1, {len(cells) // 4 - 1}) {_format(tau_anova(cells))}")
    if args.write:
        write_ranking_values(
            args.model,
            {
                "decision_sd": fitted.ranking.decision_sd,
                "xai_perception_sd": fitted.ranking.xai_perception_sd,
            },
        )
        print(f"written to {args.model}")
    return 0


def _format(summary: dict[str, float]) -> str:
    return ", ".join(f"{k}={v:.2f}" for k, v in summary.items())


if __name__ == "__main__":
    raise SystemExit(main())
