"""An in-memory stand-in for the server's SessionHub, with a scripted session.

:class:`FakeHub` implements exactly what the console uses (``subscribe``,
``unsubscribe``, ``snapshot``, ``await control``); its snapshot knows no
session, so what a late console sees comes from the console's own history.
:class:`ScriptedSession` plays a short session through it with the real
World (ray casting) and the real object-importance mapping, and honours the
experimenter's controls as the server does: pause holds the next trial until
resume, repeat re-presents the current trial with the next attempt number,
skip moves on, abort ends the session.
"""

from __future__ import annotations

import asyncio
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.stats import kendalltau

from study.errors import StudyError
from study.nav import Pose, Scene, World
from study.protocol import default_nav_settings
from study.xai.attribution import object_importance

CLASSES = ("chair", "table", "plant", "box", "shelf")
SHAPES = {"plant": "circle"}


class FakeControlError(StudyError):
    """A control the scripted session refuses in its current phase."""


def make_scene(index: int) -> Scene:
    """A study-like scene: robot at the origin, goal 5 m ahead, five obstacles by the way."""
    rng = np.random.default_rng(index)
    obstacles = []
    for k, semantic_class in enumerate(CLASSES):
        x = 1.0 + 0.8 * k + rng.uniform(-0.2, 0.2)
        y = (1 if k % 2 else -1) * rng.uniform(0.6, 1.4)
        obstacles.append(
            {
                "id": f"o{k + 1}",
                "class": semantic_class,
                "shape": SHAPES.get(semantic_class, "box"),
                "x": x,
                "y": y,
                "yaw": float(rng.uniform(0, math.pi)),
                "length": 0.6,
                "width": 0.5 if semantic_class != "plant" else 0.6,
                "height": 1.0,
            }
        )
    return Scene.from_dict(
        {
            "id": f"s{index:02d}",
            "start": {"x": 0.0, "y": 0.0, "yaw": 0.0},
            "goal": {"x": 5.0, "y": 0.3},
            "obstacles": obstacles,
        }
    )


@dataclass
class FakeHub:
    """The console-facing side of a session hub, in memory."""

    participant: str = "P007"
    queues: list[asyncio.Queue[dict[str, Any]]] = field(default_factory=list)
    controls: list[tuple[str, str | None, str | None]] = field(default_factory=list)
    session: ScriptedSession | None = None

    def subscribe(self) -> asyncio.Queue[dict[str, Any]]:
        queue: asyncio.Queue[dict[str, Any]] = asyncio.Queue()
        self.queues.append(queue)
        return queue

    def unsubscribe(self, queue: asyncio.Queue[dict[str, Any]]) -> None:
        self.queues.remove(queue)

    def snapshot(self) -> dict[str, Any]:
        return {"study": "demo", "server": {"host": "127.0.0.1"}, "sessions": []}

    async def control(
        self, action: str, reason: str | None = None, note: str | None = None
    ) -> None:
        if self.session is not None:
            self.session.check_control(action)
        self.controls.append((action, reason, note))
        self.publish(
            {"kind": "control", "ok": True, "action": action, "reason": reason, "note": note}
        )
        if self.session is not None:
            self.session.apply_control(action, reason)

    def publish(self, event: dict[str, Any]) -> None:
        # Like the server's hub: every event names its participant and carries a time.
        event = {"t": time.time(), "participant": self.participant, **event}
        for queue in self.queues:
            queue.put_nowait(event)


CONDITIONS = (
    {"name": "XAI", "xai": True, "lidar": False},
    {"name": "None", "xai": False, "lidar": False},
    {"name": "XAI+Lidar", "xai": True, "lidar": True},
    {"name": "Lidar", "xai": False, "lidar": True},
)


@dataclass
class ScriptedSession:
    """A short session: 2 training trials, then ``blocks`` x ``trials`` study trials."""

    hub: FakeHub
    blocks: int = 2
    trials: int = 3
    training_trials: int = 2
    steps: int = 8
    step_s: float = 0.02
    ranking_seed: int = 0
    taus: list[tuple[str, float]] = field(default_factory=list)
    presented: list[tuple[str, int]] = field(default_factory=list)
    repeated: list[tuple[str, int]] = field(default_factory=list)
    _resumed: asyncio.Event = field(default_factory=asyncio.Event)
    held: bool = False  # the scripted session is blocked at a pause (tests wait on it)
    _repeat: bool = False
    _abort: str | None = None
    phase: str = "setup"

    def __post_init__(self) -> None:
        self._resumed.set()
        self.hub.session = self

    def check_control(self, action: str) -> None:
        if action in ("repeat", "skip") and self.phase not in ("training", "trial"):
            raise FakeControlError(f"cannot {action} in state {self.phase}; there is no trial")
        if self.phase in ("done", "aborted") and action != "note":
            raise FakeControlError(f"the session is {self.phase}")

    def apply_control(self, action: str, reason: str | None) -> None:
        if action == "pause":
            self._resumed.clear()
            self.hub.publish({"kind": "paused", "paused": True})
        elif action == "resume":
            self._resumed.set()
            self.hub.publish({"kind": "paused", "paused": False})
        elif action == "repeat":
            self._repeat = True
            self.repeated.append(self.presented[-1])
            self.hub.publish(
                {
                    "kind": "log",
                    "level": "warning",
                    "source": "session",
                    "message": f"trial will be repeated: {reason}",
                }
            )
        elif action == "abort":
            self._abort = reason
            self._resumed.set()

    async def run(self) -> None:
        hub = self.hub
        order = [
            {
                "block": b + 1,
                "condition": CONDITIONS[b]["name"],
                "scenario_set": b + 1,
                "scenarios": [f"s{b * self.trials + t + 1:02d}" for t in range(self.trials)],
            }
            for b in range(self.blocks)
        ]
        hub.publish(
            {
                "kind": "session",
                "study": "demo",
                "title": "Immersive Explainability (fake)",
                "participant": "P007",
                "participant_source": "order ledger",
                "data_path": "data/raw/demo/P007",
                "order": order,
                "training": ["t01", "t02"],
                "pairing_token": None,
                "token_required": False,
                "questionnaire_items": ["Q1", "Q2", "Q3", "Q4", "Q5", "Q6", "Q7", "Q8"],
                "reverse_coded": ["Q2", "Q4", "Q6"],
            }
        )
        hub.publish(
            {
                "kind": "headset",
                "connected": True,
                "device_id": "sim-1",
                "latency_ms": 0.8,
                "last_heartbeat": time.time(),
            }
        )
        started = time.time()
        self._set_phase("demographics")
        hub.publish(
            {"kind": "form", "form": "demographics", "answers": {"age": 24, "gender": "woman"}}
        )
        self._set_phase("training")
        for t in range(self.training_trials):
            if not await self._trial(
                f"t0{t + 1}", None, t + 1, self.training_trials, make_scene(100 + t), CONDITIONS[2]
            ):
                return
        for b, block in enumerate(order):
            condition = CONDITIONS[b]
            for t, scenario in enumerate(block["scenarios"]):
                if not await self._trial(
                    scenario, b + 1, t + 1, self.trials, make_scene(b * self.trials + t), condition
                ):
                    return
            self._set_phase("questionnaire", block=b + 1, condition=condition["name"])
            for item in range(1, 9):
                hub.publish(
                    {
                        "kind": "questionnaire",
                        "block": b + 1,
                        "condition": condition["name"],
                        "item": f"Q{item}",
                        "answer": 1 + (item + b) % 7,
                        "reverse_coded": item in (2, 4, 6),
                    }
                )
        self._set_phase("freeform")
        hub.publish({"kind": "form", "form": "freeform", "answers": {"FQ1": "avoid obstacles"}})
        self._set_phase("done")
        self._summary("done", started)

    def _set_phase(self, phase: str, **fields: Any) -> None:
        self.phase = phase
        self.hub.publish({"kind": "phase", "phase": phase, "blocks": self.blocks, **fields})

    def _summary(self, status: str, started: float) -> None:
        self.hub.publish(
            {
                "kind": "summary",
                "status": status,
                "trials_done": len(self.taus),
                "trials_total": self.blocks * self.trials,
                "aborted_attempts": sum(1 for _, a in self.presented if a > 1),
                "duration_s": time.time() - started,
                "data_path": "data/raw/demo/P007",
            }
        )

    async def _trial(
        self,
        scenario_id: str,
        block: int | None,
        trial: int,
        trials: int,
        scene: Scene,
        condition: dict[str, Any],
    ) -> bool:
        attempt = 1
        while True:
            await self._hold()
            if self._abort is not None:
                self._set_phase("aborted", reason=self._abort)
                self._summary("aborted", time.time())
                return False
            phase = "training" if block is None else "trial"
            self._set_phase(
                phase,
                block=block,
                trial=trial,
                trials=trials,
                condition=condition["name"],
                paused=not self._resumed.is_set(),
            )
            self._repeat = False
            trial_id = f"{scenario_id}#{block or 0}"
            self.presented.append((trial_id, attempt))
            self.hub.publish(
                {
                    "kind": "trial",
                    "trial_id": trial_id,
                    "scenario_id": scenario_id,
                    "block": block,
                    "trial": trial,
                    "attempt": attempt,
                    "condition": condition,
                    "scene": scene.to_dict(),
                }
            )
            importance = await self._drive(trial_id, scene)
            if not self._repeat:
                self._rank(trial_id, block, trial, condition, scene, importance)
                return True
            attempt += 1

    async def _hold(self) -> None:
        """Wait while paused, with ``held`` set so a test can see the session is blocked."""
        if not self._resumed.is_set():
            self.held = True
            await self._resumed.wait()
            self.held = False

    async def _drive(self, trial_id: str, scene: Scene) -> np.ndarray:
        world = World(scene, default_nav_settings())
        pose = scene.start
        importance = np.zeros(len(scene.obstacles))
        for step in range(self.steps):
            await self._hold()  # a pause holds the drive, as the server holds a trial
            scan = world.scan(pose)
            pooled = world.state(pose, scan)[:15]
            g_star = (pooled.max() - pooled) / max(float(np.ptp(pooled)), 1e-9)
            importance = object_importance(
                g_star, scan.distances, scan.hit_index, len(scene.obstacles)
            )
            self.hub.publish(
                {
                    "kind": "step",
                    "trial_id": trial_id,
                    "step": step,
                    "pose": {"x": pose.x, "y": pose.y, "yaw": pose.yaw},
                    "distances": [round(d, 3) for d in scan.distances.tolist()],
                    "hit_ids": scan.hit_ids(scene),
                    "g_star": g_star.tolist(),
                    "importance": dict(zip(scene.obstacle_ids, importance.tolist(), strict=True)),
                }
            )
            pose = Pose(pose.x + 0.15, pose.y + 0.02 * math.sin(step), pose.yaw + 0.03)
            await asyncio.sleep(self.step_s)
        return importance

    def _rank(
        self,
        trial_id: str,
        block: int | None,
        trial: int,
        condition: dict[str, Any],
        scene: Scene,
        importance: np.ndarray,
    ) -> None:
        ids = list(scene.obstacle_ids)
        truth = [ids[i] for i in np.argsort(-importance, kind="stable")]
        rng = np.random.default_rng(self.ranking_seed + len(self.presented))
        ranking = list(truth)
        i, j = rng.choice(len(ids), size=2, replace=False)
        ranking[i], ranking[j] = ranking[j], ranking[i]
        ranks = [ranking.index(o) + 1 for o in ids]
        result = kendalltau(ranks, -importance)
        tau = float(result.statistic) if np.isfinite(result.statistic) else None
        if block is not None and tau is not None:
            self.taus.append((condition["name"], tau))
        self.hub.publish(
            {
                "kind": "ranking",
                "trial_id": trial_id,
                "block": block,
                "trial": trial,
                "condition": condition["name"],
                "training": block is None,
                "ranking": ranking,
                "ground_truth": truth,
                "ground_truth_importance": dict(zip(ids, importance.tolist(), strict=True)),
                "tau": tau,
            }
        )
