"""``xvr xai``: the attribution figures of the paper from the shipped policy.

``xvr xai figures`` drives the policy through seeded study-like random worlds
or the study's scenarios (:mod:`study.xai.sampling`), explains every step
and writes, in ``--out``:

- ``attribution_distribution.{png,pdf}``: paper Fig. 5 (a: raw lidar and
  goal g, log counts; b: g*);
- ``example_scenes.{png,pdf}``: paper Fig. 6 (robot facing right, rays
  coloured by g*);
- ``attributions.npz``: the per-step arrays behind the figures;
- ``summary.json``: policy hash, seed, counts and attribution statistics.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from study.errors import StudyError

DEFAULT_OUT = Path("reports/xai")


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser("xai", help="attribution figures (paper Fig. 5 and 6)")
    commands = parser.add_subparsers(dest="xai_command", metavar="XAI_COMMAND", required=True)
    figures = commands.add_parser(
        "figures", help="attribution distribution and example scenes from policy drives"
    )
    figures.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    policy = figures.add_mutually_exclusive_group()
    policy.add_argument("--policy", type=Path, default=None, help="policy folder (data/policy)")
    policy.add_argument(
        "--random-actor",
        action="store_true",
        help="use a seeded untrained actor (to try the pipeline before a policy is shipped)",
    )
    figures.add_argument(
        "--scenarios",
        action="store_true",
        help="drive the study's 48 scenarios instead of random worlds",
    )
    figures.add_argument(
        "--scenario-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="scenario file for --scenarios (default data/design/scenarios.json)",
    )
    figures.add_argument("--episodes", type=int, default=500, help="random drives (default 500)")
    figures.add_argument(
        "--steps", type=int, default=None, help="steps per drive (default: the protocol's drive)"
    )
    figures.add_argument("--examples", type=int, default=4, help="example scenes (default 4)")
    figures.add_argument("--seed", type=int, default=0, help="world seed (default 0)")
    figures.set_defaults(func=run_figures)


def run_figures(args: argparse.Namespace) -> int:
    import numpy as np
    import torch
    from tqdm import tqdm

    from study.policy.network import DEFAULT_POLICY_DIR, ActorNetwork, load_policy
    from study.protocol import load_protocol
    from study.xai.figures import (
        ExamplePanel,
        attribution_distribution_figure,
        example_scene_figure,
    )
    from study.xai.live import Explainer
    from study.xai.sampling import in_robot_frame, rollout_attributions, study_like_scene

    for name in ("episodes", "examples"):
        if getattr(args, name) < 1:
            raise StudyError(f"--{name} must be at least 1, got {getattr(args, name)}")
    if args.steps is not None and args.steps < 1:
        raise StudyError(f"--steps must be at least 1, got {args.steps}")
    if args.random_actor:
        torch.manual_seed(args.seed)
        actor, policy_name = ActorNetwork(17, 2, (256, 128, 64)).eval(), "random (untrained)"
    else:
        loaded = load_policy(args.policy or DEFAULT_POLICY_DIR)
        actor, policy_name = loaded.actor, loaded.content_hash
    explainer = Explainer(actor)
    steps = args.steps or load_protocol().timing.drive_steps
    if args.scenarios:
        from study.design import DEFAULT_SCENARIOS_PATH, load_scenarios

        path = args.scenario_file or DEFAULT_SCENARIOS_PATH
        scenes = [in_robot_frame(s.scene) for s in load_scenarios(path).study]
        source = f"study scenarios {path}"
    else:
        scenes = [study_like_scene(args.seed, episode) for episode in range(args.episodes)]
        source = f"random study-like worlds, seed {args.seed}"
    sample = rollout_attributions(
        explainer,
        scenes,
        steps=steps,
        progress=lambda scenes: tqdm(scenes, desc="drives", unit="drive"),
    )
    args.out.mkdir(parents=True, exist_ok=True)
    distribution = attribution_distribution_figure(sample.g_lidar, sample.g_goal, sample.g_star)
    panels = []
    for episode, scene in enumerate(scenes[: args.examples]):
        first = int(np.flatnonzero(sample.episode == episode)[0])
        panels.append(ExamplePanel(scene, scene.start, sample.g_star[first], title=scene.id))
    examples = example_scene_figure(panels)
    written = []
    for figure, stem in ((distribution, "attribution_distribution"), (examples, "example_scenes")):
        for suffix in ("png", "pdf"):
            path = args.out / f"{stem}.{suffix}"
            figure.savefig(path, dpi=200)
            written.append(path)
    np.savez_compressed(
        args.out / "attributions.npz",
        **{name: getattr(sample, name) for name in sample.__dataclass_fields__},
    )
    summary = {
        "policy": policy_name,
        "worlds": source,
        "drives": len(scenes),
        "steps_per_drive": steps,
        "states": len(sample),
        "degenerate_states": int(sample.degenerate.sum()),
        "lidar_g": _describe(sample.g_lidar),
        "goal_g": _describe(sample.g_goal),
        "g_star": _describe(sample.g_star),
        "g_star_mean_by_sector": [round(float(m), 4) for m in sample.g_star.mean(axis=0)],
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"{len(sample)} states from {len(scenes)} drives "
        f"({summary['degenerate_states']} degenerate) -> {args.out}/"
    )
    for path in written:
        print(f"  {path}")
    return 0


def _describe(values: object) -> dict[str, float]:
    import numpy as np

    array = np.asarray(values, dtype=float).ravel()
    return {
        "mean": float(array.mean()),
        "median": float(np.median(array)),
        "min": float(array.min()),
        "max": float(array.max()),
        "fraction_positive": float((array > 0).mean()),
    }
