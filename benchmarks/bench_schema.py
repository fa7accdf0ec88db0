"""The codec's schema check of a headset ``state``: fastjsonschema, msgspec, the old compiler.

Ways to answer "is this ``state`` valid?" on the same frames (a real 360-ray
scan of a five-object scene, about 5 KB):

- ``fastjsonschema``: the codec's check (:func:`study.sansio.codec.fast_check`)
  on the schema file less the two 360-entry arrays' items, which the codec
  checks with bulk rules; and on the whole schema (arrays' items too) to see
  whether it could take over the bulk rules; after ``json.loads``;
- ``fastschema``: the hand-written schema compiler the codec used before
  (``study/server/fastschema.py``, removed), on the same reduced schema, when
  given its file with ``--fastschema``;
- ``msgspec``: decode and validate in one pass into a ``msgspec.Struct``
  written to mirror ``state.json`` (msgspec cannot read a JSON Schema).

and the codec's whole ``Codec.decode`` (with the hand-written check put in
its place too, given ``--fastschema``). ``jsonschema`` (the codec's
authority, asked only on a "no" for the message) is timed for reference.

Run (the first line fetches the removed compiler from history)::

    git show 81df90e:study/server/fastschema.py > /tmp/fastschema.py
    PYTHONPATH=. nice -n 10 .venv/bin/python benchmarks/bench_schema.py \
        --fastschema /tmp/fastschema.py [--rounds 15 --frames 1000]

Rounds interleave the contenders so a change of load hits each alike. Each
round times the contender over every frame in CPU time of this process
(``time.process_time``: on the shared machine wall time mostly measures the
wait for a core) and in wall time; the median over rounds of the per-frame
mean is reported, with the CPU times' spread. Results (machine, load) go to
``benchmarks/README.md``.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import importlib.util
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal

import fastjsonschema
import jsonschema
import msgspec
import numpy as np

from study.nav import World, random_scene
from study.protocol import default_nav_settings
from study.sansio.codec import BULK_ARRAYS, Check, Codec, StateReport, fast_check, load_schemas

NonNegative = Annotated[float, msgspec.Meta(ge=0)]


class Point(msgspec.Struct, forbid_unknown_fields=True):
    x: float
    y: float


class Pose2D(msgspec.Struct, forbid_unknown_fields=True):
    x: float
    y: float
    yaw: float


class State(msgspec.Struct, forbid_unknown_fields=True):
    """``state.json`` as msgspec types (integers must be JSON integers here, unlike the schema)."""

    type: Literal["state"]
    seq: Annotated[int, msgspec.Meta(ge=1)]
    trial_id: Annotated[str, msgspec.Meta(min_length=1, max_length=64)]
    attempt: Annotated[int, msgspec.Meta(ge=1)]
    step: Annotated[int, msgspec.Meta(ge=0)]
    t: NonNegative
    pose: Pose2D
    goal: Point
    distances: Annotated[list[NonNegative], msgspec.Meta(min_length=1, max_length=4096)]
    hit_ids: Annotated[list[str | None], msgspec.Meta(min_length=1, max_length=4096)]


def state_frames(count: int) -> list[str]:
    """``count`` state frames of one scene, the pose moving a little each step."""
    settings = default_nav_settings()
    scene = random_scene(np.random.default_rng(3), n_obstacles=5)
    world = World(scene, settings)
    frames = []
    for step in range(count):
        pose = dataclasses.replace(scene.start, x=scene.start.x + 0.001 * (step % 50))
        scan = world.scan(pose)
        frames.append(
            json.dumps(
                {
                    "type": "state",
                    "seq": 10 + step,
                    "trial_id": "B1-T01",
                    "attempt": 1,
                    "step": step % 30,
                    "t": 0.1 * (step % 30),
                    "pose": pose.as_dict(),
                    "goal": {"x": scene.goal[0], "y": scene.goal[1]},
                    "distances": scan.distances.tolist(),
                    "hit_ids": scan.hit_ids(scene),
                }
            )
        )
    return frames


def hand_written_compiler(path: Path) -> Callable[[dict[str, Any]], Check]:
    """``compile_schema`` of the removed ``fastschema.py`` at ``path``."""
    spec = importlib.util.spec_from_file_location("fastschema", path)
    assert spec is not None and spec.loader is not None, path
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.compile_schema  # type: ignore[no-any-return]


def contenders(frames: list[str], fastschema: Path | None) -> dict[str, Callable[[], object]]:
    schema = load_schemas()["headset"]["state"]
    reduced = _reduced("state")
    parsed = [json.loads(frame) for frame in frames]
    encoded = [frame.encode() for frame in frames]
    library_reduced = fast_check(reduced)
    library_full = fast_check(schema)
    reference = jsonschema.Draft202012Validator(reduced)
    decoder = msgspec.json.Decoder(State)
    assert all(library_reduced(d) and library_full(d) for d in parsed)
    assert all(reference.is_valid(d) for d in parsed[:20])
    assert all(isinstance(decoder.decode(b), State) for b in encoded)

    def each(fn: Callable[[Any], object], inputs: list[Any]) -> Callable[[], object]:
        return lambda: [fn(item) for item in inputs]

    codec = Codec(rays=360, range_m=6.0)
    runs = {
        "check only: fastjsonschema (reduced schema)": each(library_reduced, parsed),
        "check only: fastjsonschema (whole schema, arrays' items too)": each(library_full, parsed),
        "check only: jsonschema (reduced schema, reference)": each(
            reference.is_valid, parsed[: max(1, len(parsed) // 20)]
        ),
        "json.loads alone": each(json.loads, frames),
        "json.loads + fastjsonschema": each(lambda f: library_reduced(json.loads(f)), frames),
        "msgspec decode + validate, one pass": each(decoder.decode, encoded),
        "Codec.decode (fastjsonschema)": each(codec.decode, frames),
    }
    if fastschema is not None:
        compile_schema = hand_written_compiler(fastschema)
        own = compile_schema(reduced)
        assert all(own(d) for d in parsed)
        codec_own = Codec(rays=360, range_m=6.0)
        codec_own._checkers = {
            kind: dataclasses.replace(checker, fast=compile_schema(_reduced(kind)))
            for kind, checker in codec_own._checkers.items()
        }
        assert all(isinstance(codec_own.decode(f), StateReport) for f in frames)
        runs["check only: fastschema (reduced schema)"] = each(own, parsed)
        runs["json.loads + fastschema"] = each(lambda f: own(json.loads(f)), frames)
        runs["Codec.decode (fastschema)"] = each(codec_own.decode, frames)
    return runs


def _reduced(kind: str) -> dict[str, Any]:
    reduced = copy.deepcopy(load_schemas()["headset"][kind])
    for name in BULK_ARRAYS.get(kind, ()):
        reduced["properties"][name].pop("items")
    return reduced


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--fastschema", type=Path, help="the removed fastschema.py, to compare")
    args = parser.parse_args()
    frames = state_frames(args.frames)
    runs = contenders(frames, args.fastschema)
    cpu: dict[str, list[float]] = {name: [] for name in runs}
    wall: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(args.rounds):
        for name, run in runs.items():
            count = args.frames // 20 if name.startswith("check only: jsonschema") else args.frames
            began_cpu, began_wall = time.process_time(), time.perf_counter()
            run()
            cpu[name].append((time.process_time() - began_cpu) / max(1, count) * 1e6)
            wall[name].append((time.perf_counter() - began_wall) / max(1, count) * 1e6)
    print(
        f"# {platform.machine()} {os.cpu_count()} cores, python {platform.python_version()}, "
        f"fastjsonschema {fastjsonschema.VERSION}, msgspec {msgspec.__version__}, "
        f"load {os.getloadavg()[0]:.2f}; frame {len(frames[0])} bytes"
    )
    print("| per state frame | CPU us, median | CPU us, min-max over rounds | wall us, median |")
    print("| --- | --- | --- | --- |")
    for name, values in cpu.items():
        print(
            f"| {name} | {statistics.median(values):.1f} | {min(values):.1f}-{max(values):.1f} "
            f"| {statistics.median(wall[name]):.1f} |"
        )


if __name__ == "__main__":
    main()
