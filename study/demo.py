"""``xvr demo``: the main job on embedded defaults, no headset needed.

Until the policy lands this drives a seeded world with a simple goal-seeking
controller and renders the rollout to ``reports/demo/``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

DEFAULT_OUT = Path("reports/demo")


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser("demo", help="run the demo on embedded defaults")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    parser.add_argument("--seed", type=int, default=7, help="world seed")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import matplotlib.pyplot as plt
    import numpy as np

    from study.nav import NavEnv
    from study.nav.render import scene_figure

    env = NavEnv()
    state, info = env.reset(seed=args.seed)
    path = [info["pose"]]
    for _ in range(env.max_episode_steps):
        bearing = float(state[-1]) * math.pi
        action = np.array([0.4, np.clip(2.0 * bearing, -1.0, 1.0)], dtype=np.float32)
        state, _, terminated, truncated, info = env.step(action)
        path.append(info["pose"])
        if terminated or truncated:
            break
    assert env.world is not None
    outcome = (
        "goal" if info.get("is_success") else "collision" if info.get("collision") else "timeout"
    )
    sectors = 1.0 - state[:-2]
    args.out.mkdir(parents=True, exist_ok=True)
    fig = scene_figure(
        env.world.scene, path[-1], path=path, sector_values=sectors, label_obstacles=True
    )
    fig.suptitle(f"seed {args.seed}: {outcome} after {len(path) - 1} steps")
    for suffix in ("png", "pdf"):
        fig.savefig(args.out / f"rollout.{suffix}")
    plt.close(fig)
    print(f"rollout: {outcome} after {len(path) - 1} steps -> {args.out / 'rollout.png'}")
    return 0
