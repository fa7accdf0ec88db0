"""Fuzzing the codec and the session state machine: no input reaches ``internal_error``.

A seeded generator of structured mutations (no hypothesis shrinking, so the
run is fast and the same every time) takes each frame a correct headset would
send next and sends mutants of it first: fields dropped, added, retyped, set
to extreme or non-finite numbers, lone surrogates, deep nesting, wrong seqs
and ids, duplicated keys, truncated or corrupted text, binary and oversized
frames. Every frame goes through the codec into the sans-I/O session, every
record it asks for is written by a real recorder, every answer is encoded.
Any exception there is what the server would answer ``internal_error``; the
test allows none, and the same session must then play to its end.
"""

from __future__ import annotations

import json
import os
import random
from pathlib import Path
from typing import Any

import pytest

from study.recording.folders import example_info
from study.recording.reader import read_table
from study.recording.writer import SessionRecorder
from study.sansio.codec import (
    MAX_FRAME_BYTES,
    ClientEvent,
    Codec,
    ProtocolViolation,
    encode,
)
from study.sansio.records import apply_records
from study.sansio.session import Phase, Session, SessionContext
from tests.server.helpers import ScriptedHeadset, context

FRAMES = 100_000
"""Frames per test run, nearly all mutants (at least 100 000)."""

SEED = 2026
MUTANTS_PER_STATE = 10
"""A session has 180 states (6 trials) and 20 other frames: the cheap ones get most mutants."""
MUTANTS_PER_FRAME = 400

WEIRD_VALUES: list[Any] = [
    None,
    True,
    False,
    0,
    -1,
    1,
    4.0,
    4.5,
    -0.0,
    2**31,
    2**63,
    -(2**63) - 1,
    2**64,
    10**300,
    1e308,
    -1e308,
    5e-324,
    "",
    "x",
    "\ud800",
    "\udfff tail",
    "o1",
    "T1",
    "B1-T01",
    "é" * 50,
    "\x00",
    "x" * 5000,
    [],
    {},
    [None],
    ["o1", "o1"],
    {"x": 0.0, "y": 0.0, "yaw": 0.0},
    json.loads("[" * 20 + "0" + "]" * 20),
]
EXTREME_INTS = [2**63, 2**63 - 1, 2**64, -(2**63) - 1, 10**18, 10**300, -1, 0]
EXTREME_FLOATS = [1e308, -1e308, 1.7976931348623157e308, 5e-324, -0.0, 1e16, -1e16]
RAW_NUMBERS = ["NaN", "Infinity", "-Infinity", "1e999", "-1e999", "1" + "0" * 400, "0x10"]
TYPES = [
    "hello",
    "ready",
    "heartbeat",
    "presence",
    "demographics",
    "instructions_done",
    "a_press",
    "state",
    "ranking",
    "questionnaire",
    "freeform",
    "teleport",
    "",
]


def _paths(value: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Paths to values in a message; long arrays contribute a few sampled items."""
    found = [prefix] if prefix else []
    if isinstance(value, dict):
        for key, item in value.items():
            found += _paths(item, (*prefix, key))
    elif isinstance(value, list):
        indices = range(len(value)) if len(value) <= 8 else (0, 1, len(value) // 2, len(value) - 1)
        for i in indices:
            found += _paths(value[i], (*prefix, i))
    return found


def _get(value: Any, path: tuple[Any, ...]) -> Any:
    for key in path:
        value = value[key]
    return value


def _set(value: Any, path: tuple[Any, ...], new: Any) -> None:
    for key in path[:-1]:
        value = value[key]
    value[path[-1]] = new


def _delete(value: Any, path: tuple[Any, ...]) -> None:
    for key in path[:-1]:
        value = value[key]
    del value[path[-1]]


def _structured(body: dict[str, Any], rng: random.Random) -> str:
    """A mutant of the message's JSON value, as compact text."""
    body = json.loads(json.dumps(body))
    paths = _paths(body)
    kind = rng.randrange(10)
    numbers = [p for p in paths if type(_get(body, p)) in (int, float)]
    if kind >= 8 and numbers:
        # An extreme of the same type: what a schema without a maximum lets through.
        path = rng.choice(numbers)
        pool = EXTREME_INTS if type(_get(body, path)) is int else EXTREME_FLOATS
        _set(body, path, rng.choice(pool))
    elif kind == 0 and paths:
        _delete(body, rng.choice(paths))
    elif kind == 1:
        body[rng.choice(["extra", "seq2", "Type", "\ud800", ""])] = rng.choice(WEIRD_VALUES)
    elif kind == 2:
        body["type"] = rng.choice(TYPES)
    elif kind == 3:
        seq = body.get("seq", 1)
        body["seq"] = rng.choice(
            [seq - 1, seq + 1, seq + 7, 0, -3, float(seq), seq + 0.5, str(seq), 2**70, None]
        )
    elif kind == 4 and isinstance(body.get("answers"), dict) and body["answers"]:
        key = rng.choice(sorted(body["answers"]))
        body["answers"][key] = rng.choice(WEIRD_VALUES)
    elif kind == 5 and isinstance(body.get("ranking"), list):
        ranking = body["ranking"]
        body["ranking"] = rng.choice(
            [ranking[:-1], [*ranking, ranking[0]], [ranking[0]] * len(ranking), ranking[::-1]]
        )
        body["revisions"] = rng.choice([0, 3, -1, 2**63, 2**62, 1.0, None])
    elif paths:
        _set(body, rng.choice(paths), rng.choice(WEIRD_VALUES))
    return json.dumps(body, allow_nan=True)


def _textual(text: str, rng: random.Random) -> str | bytes:
    """A mutant of the frame's text."""
    kind = rng.randrange(9)
    if kind == 0:
        return text[: rng.randrange(len(text))]
    if kind == 1:
        i = rng.randrange(len(text))
        return text[:i] + rng.choice('{}[]",:\\ x0-\ud800é') + text[i + 1 :]
    if kind == 2:
        depth = rng.choice([15, 17, 100, 1_000, 20_000])
        return "[" * depth + text + "]" * depth
    if kind == 3:
        depth = rng.choice([15, 17, 5_000])
        return text[:-1] + ', "deep": ' + "[" * depth + "]" * depth + "}"
    if kind == 4:
        return text.replace(":", ": " + rng.choice(RAW_NUMBERS) + ', "_":', 1)
    if kind == 5:
        return text.encode("utf-8")
    if kind == 6:
        return text[:-1] + ', "pad": "' + "x" * MAX_FRAME_BYTES + '"}'
    if kind == 7:
        return (
            text.replace('"', '"\\ud83d', 1)
            if rng.random() < 0.5
            else text.replace(': "', ': "\\udc00', 1)
        )
    return "{" + text[1:-1] + "," + text[1:-1] + "}"  # every key twice


def mutants(frame: str, rng: random.Random, count: int) -> list[str | bytes]:
    body = json.loads(frame)
    return [
        _structured(body, rng) if rng.random() < 0.6 else _textual(frame, rng) for _ in range(count)
    ]


class FuzzRun:
    """One session fed through the codec, recording everything with a real recorder."""

    def __init__(self, ctx: SessionContext, codec: Codec, root: Path) -> None:
        self.ctx, self.codec = ctx, codec
        self.session = Session(ctx)
        self.recorder = SessionRecorder.open(
            root, "fuzz", ctx.plan.participant, info=example_info()
        )
        self.t = 0.0
        self.frames = 0
        self.codes: dict[str, int] = {}
        self.commit(self.session.start(self.t))

    def commit(self, result: Any) -> None:
        apply_records(self.recorder, result.records, self.ctx.protocol)
        for message in result.messages:
            encode(message)

    def send(self, frame: str | bytes) -> Any:
        """One frame in; an exception here is an internal error (the test fails with it)."""
        self.t += 0.01
        self.frames += 1
        decoded = self.codec.decode(frame)
        try:
            result = self.session.receive(decoded, self.t)
            self.commit(result)
        except Exception as exc:
            raise AssertionError(f"internal error on frame {frame[:300]!r}: {exc!r}") from exc
        if result.violation is not None:
            code = result.violation.code.value
            self.codes[code] = self.codes.get(code, 0) + 1
        return decoded, result


def _renumber(frame: str, seq: int) -> str:
    body = json.loads(frame)
    body["seq"] = seq
    return json.dumps(body)


def fuzz_session(ctx: SessionContext, codec: Codec, root: Path, rng: random.Random) -> FuzzRun:
    """One session played to its end, each correct frame preceded by mutants of it
    (:data:`MUTANTS_PER_STATE` of a 6 KB state, :data:`MUTANTS_PER_FRAME` of any other).

    A mutant that is itself a valid next event is applied like any other; the
    headset then resynchronises as a reconnecting one would (``ready``, then the
    phase's command), so the fuzzing goes on from wherever the session is.
    """
    run = FuzzRun(ctx, codec, root)
    headset = ScriptedHeadset()
    outbox = [json.dumps({"type": "ready"})]
    resyncs = 0
    while outbox:
        frame = outbox.pop(0)
        applied = False
        count = MUTANTS_PER_STATE if '"state"' in frame[:20] else MUTANTS_PER_FRAME
        for mutant in mutants(frame, rng, count):
            before = run.session.state.last_seq
            decoded, result = run.send(mutant)
            if (
                result.violation is None
                and isinstance(decoded, ClientEvent)
                and decoded.seq == before + 1
            ):
                applied = True
                break
        if not applied:
            if "seq" in json.loads(frame):
                headset.seq = run.session.state.last_seq + 1
                frame = _renumber(frame, headset.seq)
            _, result = run.send(frame)
            if result.violation is None:
                for message in result.wire_messages:
                    outbox.extend(headset.respond(message))
                continue
        # An applied mutant (or a correct frame it made stale): resynchronise.
        resyncs += 1
        assert resyncs < 500, run.codes
        headset.seq = run.session.state.last_seq
        outbox = [json.dumps({"type": "ready"})]
    run.recorder.close()
    return run


@pytest.mark.slow
def test_no_frame_reaches_internal_error_and_the_session_still_plays(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Durability is tested elsewhere (tests/recording); here a fsync per part on a shared,
    # loaded disk would cost minutes, so the recorder writes without it.
    monkeypatch.setattr(os, "fsync", lambda fd: None)
    ctx = context(trials_per_block=1)
    codec = Codec(rays=360, range_m=6.0)
    rng = random.Random(SEED)
    frames, codes = 0, set()
    runs = 0
    while frames < FRAMES:
        runs += 1
        root = tmp_path / f"run{runs}"
        run = fuzz_session(ctx, codec, root, rng)
        frames += run.frames
        codes |= set(run.codes)

        # Nothing reached internal_error (run.send raises on it) and the session played on.
        assert run.session.state.phase is Phase.DONE
        folder = root / "fuzz" / ctx.plan.participant
        trials = read_table(folder, "trials").to_pylist()
        completed = {(t["phase"], t["trial_index"]) for t in trials if t["status"] == "completed"}
        assert len(completed) == len(ctx.plan.trials)
        kinds = read_table(folder, "events").column("kind").to_pylist()
        assert kinds.count("rejected") <= 20 * len(run.codes)  # the rest are counted
        assert "rejected_counts" in kinds

    assert frames >= FRAMES
    assert "internal_error" not in codes
    assert {"too_deep", "invalid_text", "malformed_json", "schema_violation"} <= codes


def test_the_mutants_are_the_same_every_run() -> None:
    frame = json.dumps({"type": "a_press", "seq": 3, "trial_id": "T1", "attempt": 1})
    assert mutants(frame, random.Random(SEED), 50) == mutants(frame, random.Random(SEED), 50)
    assert not isinstance(Codec(rays=4, range_m=6.0).decode(frame), ProtocolViolation)
