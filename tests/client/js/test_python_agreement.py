"""The participant app's JS kinematics and lidar agree with the server's study.nav.

The server integrates the robot again and casts the lidar at the reported pose, and
refuses a state that disagrees (protocol 1.3.0, pose_mismatch / lidar_mismatch), so the
browser's sim.js must reproduce study.nav.geometry and study.nav.kinematics: here on
seeded random scenes (boxes and circles, the robot near and among them, grazing rays
included), compared to 1e-9 m / rad and hit ids exactly.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from study.nav import random_scene
from study.nav.geometry import Pose, cast_rays, ray_directions
from study.nav.kinematics import unicycle_step

NODE = shutil.which("node")
SCRIPT = Path(__file__).with_name("agreement.mjs")
pytestmark = [
    pytest.mark.subprocess,
    pytest.mark.skipif(NODE is None, reason="needs node (Debian: apt-get install nodejs)"),
]


def _fixtures(seed: int = 13, scenes: int = 12, poses: int = 25) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(scenes):
        scene = random_scene(rng, n_obstacles=5, scene_id=f"r{k}")
        obstacles = scene.to_dict()["obstacles"]
        sample = []
        for _ in range(poses):
            # around the obstacles, sometimes right at one (grazing and inside rays included)
            o = obstacles[int(rng.integers(len(obstacles)))]
            radius = float(rng.uniform(0.0, 2.5))
            angle = float(rng.uniform(-math.pi, math.pi))
            sample.append(
                {
                    "x": o["x"] + radius * math.cos(angle),
                    "y": o["y"] + radius * math.sin(angle),
                    "yaw": float(rng.uniform(-math.pi, math.pi)),
                }
            )
        velocities = [[float(rng.uniform(0, 0.5)), float(rng.uniform(-1, 1))] for _ in range(30)]
        out.append(
            {
                "obstacles": obstacles,
                "rays": 360,
                "range": 6.0,
                "poses": sample,
                "start": {"x": 0.0, "y": 0.0, "yaw": float(rng.uniform(-math.pi, math.pi))},
                "velocities": velocities,
                "dt": 0.1,
                "scene": scene,
            }
        )
    return out


def test_js_lidar_and_kinematics_match_study_nav() -> None:
    fixtures = _fixtures()
    payload = json.dumps([{k: v for k, v in f.items() if k != "scene"} for f in fixtures])
    done = subprocess.run(
        [str(NODE), str(SCRIPT)], input=payload, capture_output=True, text=True, check=True
    )
    answers = json.loads(done.stdout)
    directions = ray_directions(360)
    rays_checked = hits_seen = 0
    for fixture, answer in zip(fixtures, answers, strict=True):
        scene = fixture["scene"]
        for pose, scan in zip(fixture["poses"], answer["scans"], strict=True):
            distances, hit_index, _ = cast_rays(
                scene.arrays, Pose(pose["x"], pose["y"], pose["yaw"]), directions, 6.0
            )
            np.testing.assert_allclose(scan["distances"], distances, rtol=0, atol=1e-9)
            assert scan["hits"] == hit_index.tolist()
            rays_checked += len(distances)
            hits_seen += int((hit_index >= 0).sum())
        pose = Pose(**fixture["start"])
        expected = [pose]
        for v, omega in fixture["velocities"]:
            pose = unicycle_step(pose, v, omega, fixture["dt"])
            expected.append(pose)
        got = np.array([[p["x"], p["y"], p["yaw"]] for p in answer["path"]])
        want = np.array([[p.x, p.y, p.yaw] for p in expected])
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert rays_checked == 12 * 25 * 360
    assert hits_seen > rays_checked // 10  # the poses do see obstacles, not only free rays
