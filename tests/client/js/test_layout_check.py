"""The trial bar the participant app places covers nothing the participant must see.

``study/client/static/js/layout.js`` places the bar from what the trial message gives (the
observer, the objects, start and goal; the path is not known before the drive). Here an
independent check in numpy, from the observer's eye at standing heights, in every shipped
scenario: no sight line from the eye to a point of an object, of its rank label, of the
goal ring, of the robot anywhere on its recorded path or of the stop sign at its recorded
halt passes through the bar.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from study.shipped import shipped_path

NODE = shutil.which("node")
SCRIPT = Path(__file__).with_name("placements.mjs")
EYES = (1.5, 1.6, 1.75)
ROBOT_RADIUS = 0.25
ROBOT_HEIGHT = 0.4
pytestmark = [
    pytest.mark.subprocess,
    pytest.mark.skipif(NODE is None, reason="needs node (Debian: apt-get install nodejs)"),
]


def _scenarios() -> list[dict[str, Any]]:
    return list(json.loads(shipped_path("design/scenarios.json").read_text())["scenarios"])


def _to_participant(observer: dict[str, float], points: np.ndarray, eye: float) -> np.ndarray:
    """World (x, y, height) rows -> the participant frame (x right, y up, -z ahead), eye at 0."""
    c, s = math.cos(observer["yaw"]), math.sin(observer["yaw"])
    dx, dy = points[:, 0] - observer["x"], points[:, 1] - observer["y"]
    return np.stack([dx * s - dy * c, points[:, 2] - eye, -(dx * c + dy * s)], axis=1)


def _box_surface(o: dict[str, Any], top: float, n: int = 7) -> np.ndarray:
    """Points on the faces of an object's box (or cylinder), floor to ``top``."""
    grid = np.linspace(-0.5, 0.5, n)
    heights = np.linspace(0.0, top, n)
    if o["shape"] == "circle":
        a = np.linspace(0, 2 * math.pi, 4 * n, endpoint=False)
        r = o["length"] / 2
        ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    else:
        u, v = o["length"], o["width"]
        edges = [
            np.stack([g * u * np.ones(n), np.full(n, side * v / 2)], 1)
            for side in (-1, 1)
            for g in [grid]
        ]
        edges += [np.stack([np.full(n, side * u / 2), grid * v], 1) for side in (-1, 1)]
        ring = np.concatenate(edges)
        c, s = math.cos(o["yaw"]), math.sin(o["yaw"])
        ring = ring @ np.array([[c, s], [-s, c]])
    ring = ring + np.array([o["x"], o["y"]])
    return np.array([[x, y, h] for x, y in ring for h in heights])


def _disc(x: float, y: float, radius: float, heights: tuple[float, ...]) -> np.ndarray:
    a = np.linspace(0, 2 * math.pi, 24, endpoint=False)
    return np.array(
        [[x + radius * math.cos(t), y + radius * math.sin(t), h] for t in a for h in heights]
    )


def _sign(x: float, y: float, centre: float, half: float) -> np.ndarray:
    """A sprite of 2 * half m centred ``centre`` m above (x, y): it faces the eye, so a
    disc of its half-diagonal in every direction holds it."""
    return np.concatenate(
        [_disc(x, y, half * math.sqrt(2), (centre - half, centre + half)), [[x, y, centre + half]]]
    )


def _must_see(scenario: dict[str, Any]) -> dict[str, np.ndarray]:
    parts: dict[str, np.ndarray] = {}
    for o in scenario["obstacles"]:
        parts[o["id"]] = _box_surface(o, o["height"])
        parts[f"label {o['id']}"] = _sign(o["x"], o["y"], o["height"] + 0.3, 0.16)
    goal = scenario["goal"]
    parts["goal"] = _disc(goal["x"], goal["y"], 0.35, (0.0, 0.11))
    path = scenario["expected"]["path"]
    parts["robot on its path"] = np.concatenate(
        [_disc(x, y, ROBOT_RADIUS, (0.0, ROBOT_HEIGHT / 2, ROBOT_HEIGHT)) for x, y, _ in path]
    )
    halt = scenario["expected"]["halt_pose"]
    parts["stop sign"] = _sign(halt["x"], halt["y"], 1.25, 0.225)
    return parts


def _covered(placement: dict[str, Any], points: np.ndarray, eye: float) -> np.ndarray:
    """Which points (relative to the eye) the bar hides: the sight line meets it first."""
    centre = np.array([placement["position"][k] for k in "xyz"]) - [0.0, eye, 0.0]
    normal = np.array(placement["forward"])
    right, up = np.array(placement["right"]), np.array(placement["up"])
    along = points @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (centre @ normal) / along
    hit = points * t[:, None] - centre
    inside = (np.abs(hit @ right) <= placement["width"] / 2) & (
        np.abs(hit @ up) <= placement["height"] / 2
    )
    return (along > 0) & (t > 0) & (t < 1) & inside


def test_the_recorded_paths_stay_in_the_corridor_the_layout_keeps_free() -> None:
    # layout.js keeps 1.25 m around the start -> goal segment free for the robot (0.25 m)
    for s in _scenarios():
        start, goal = (
            np.array([s["start"]["x"], s["start"]["y"]]),
            np.array([s["goal"]["x"], s["goal"]["y"]]),
        )
        path = np.array(s["expected"]["path"])[:, :2]
        d = goal - start
        t = np.clip(((path - start) @ d) / (d @ d), 0, 1)
        gap = np.linalg.norm(path - (start + t[:, None] * d), axis=1).max()
        assert gap + ROBOT_RADIUS <= 1.25, (
            f"{s['id']}: the robot leaves the corridor by {gap:.2f} m"
        )


def test_the_bar_hides_nothing_of_any_shipped_scenario_from_the_eye() -> None:
    scenarios = _scenarios()
    cases = [(s, eye) for s in scenarios for eye in EYES]
    payload = json.dumps([{"scenario": s, "eye": eye} for s, eye in cases])
    done = subprocess.run(
        [str(NODE), str(SCRIPT)], input=payload, capture_output=True, text=True, check=True
    )
    placements = json.loads(done.stdout)["placements"]
    assert len(placements) == len(scenarios) * len(EYES) == 150
    hidden = []
    for (scenario, eye), placement in zip(cases, placements, strict=True):
        assert placement["clear"], scenario["id"]
        for name, points in _must_see(scenario).items():
            covered = _covered(placement, _to_participant(scenario["observer"], points, eye), eye)
            if covered.any():
                hidden.append(f"{scenario['id']} at {eye} m: {name} ({int(covered.sum())} points)")
    assert hidden == []


def test_the_check_sees_what_the_old_fixed_bar_hid() -> None:
    # the bar the app drew before the layout: 0.95 m high and 1.1 m ahead, tilted to the eye
    el = math.atan2(0.95 - 1.6, 1.1)
    old = {
        "position": {"x": 0.0, "y": 0.95, "z": -1.1},
        "forward": [0.0, math.sin(el), -math.cos(el)],
        "right": [1.0, 0.0, 0.0],
        "up": [0.0, math.cos(el), math.sin(el)],
        "width": 1.1,
        "height": 0.42,
    }
    goals = [
        s["id"]
        for s in _scenarios()
        if _covered(old, _to_participant(s["observer"], _must_see(s)["goal"], 1.6), 1.6).any()
    ]
    assert len(goals) >= 9, goals
