"""``xvr policy train`` and ``xvr policy evaluate``.

``train`` runs the configured TD3 training, keeps the best validated actor and
writes a shipped-policy folder: ``actor.pt`` + ``policy.json`` (via
:func:`~study.policy.network.save_policy`), ``training_log.csv`` (one row per
episode), ``validation_log.csv`` and ``evaluation.json`` (the held-out test).
``evaluate`` re-runs the held-out test on any policy folder.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from study import data_root
from study.common_cli import add_policy_option
from study.errors import PolicyError
from study.policy.config import DEFAULT_CONFIG_PATH
from study.policy.files import ACTOR_FILE, DEFAULT_POLICY_DIR, METADATA_FILE


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser("policy", help="train and evaluate the TD3 navigation policy")
    commands = parser.add_subparsers(dest="policy_command", metavar="ACTION", required=True)

    train = commands.add_parser("train", help="train TD3 and write a policy folder")
    train.add_argument(
        "--config",
        type=Path,
        default=DEFAULT_CONFIG_PATH,
        help="training YAML (default: the shipped td3.yaml)",
    )
    train.add_argument(
        "--out", type=Path, default=None, help="policy folder (default: DATA_ROOT/policy)"
    )
    train.add_argument(
        "--timesteps", type=int, default=None, help="override total_timesteps (a short run)"
    )
    train.add_argument(
        "--label", default=None, help="label stored in policy.json (default: full or short run)"
    )
    train.add_argument(
        "--test-episodes", type=int, default=None, help="held-out test worlds after training"
    )
    train.add_argument("--force", action="store_true", help="replace a policy already in --out")
    train.set_defaults(func=run_train)

    evaluate = commands.add_parser("evaluate", help="evaluate a policy on held-out worlds")
    add_policy_option(evaluate, default=DEFAULT_POLICY_DIR)
    evaluate.add_argument(
        "--config",
        type=Path,
        default=None,
        help="training YAML for seeds and test worlds (default: the policy's)",
    )
    evaluate.add_argument("--episodes", type=int, default=500, help="number of held-out worlds")
    evaluate.add_argument(
        "--facing-goal",
        action="store_true",
        help="study-like worlds: the robot starts facing the goal",
    )
    evaluate.add_argument(
        "--out", type=Path, default=None, help="evaluation JSON (default: print only)"
    )
    evaluate.set_defaults(func=run_evaluate)


def run_train(args: argparse.Namespace) -> int:
    from study.policy.config import load_training_config

    config = load_training_config(args.config)
    if args.timesteps is not None:
        if args.timesteps < 1:
            raise PolicyError(f"--timesteps must be at least 1, got {args.timesteps}")
        from study.policy.training import with_timesteps

        config = with_timesteps(config, args.timesteps)
    out: Path = args.out or data_root.policy()
    if (out / ACTOR_FILE).exists() and not args.force:
        raise PolicyError(
            f"{out} already holds a policy; pass --force to replace it or choose another --out"
        )
    from study.policy.training import StopRequest, train_and_ship

    label = args.label or (
        "full run"
        if args.timesteps is None
        else f"short run of {args.timesteps} steps, provisional: not the final policy"
    )
    stop = StopRequest()
    with _stop_on_signal(stop):
        summary = train_and_ship(
            config, out, label=label, test_episodes=args.test_episodes, progress=True, stop=stop
        )
    for test in summary["evaluation"].values():
        print(_format_summary(test))
    print(
        f"trained {summary['total_timesteps']} steps in {summary['wall_time_s']:.0f} s "
        f"({summary['steps_per_s']:.0f} steps/s) -> {out}"
    )
    return 0


@contextlib.contextmanager
def _stop_on_signal(stop: Any) -> Iterator[None]:
    """The first Ctrl-C (or SIGTERM) ends training cleanly: the best actor so far is
    tested and shipped, labelled as stopped early. A second Ctrl-C aborts."""

    def request(signum: int, frame: Any) -> None:
        print(
            "\nxvr policy train: stopping after this step; the best actor so far is tested "
            "and shipped (Ctrl-C again to abort)",
            file=sys.stderr,
        )
        stop.requested = True
        signal.signal(signal.SIGINT, signal.default_int_handler)

    previous = {sig: signal.signal(sig, request) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_evaluate(args: argparse.Namespace) -> int:
    from study.policy.evaluation import held_out_evaluation
    from study.policy.network import load_policy

    if args.episodes < 1:
        raise PolicyError(f"--episodes must be at least 1, got {args.episodes}")
    policy = load_policy(args.policy)
    config = _config_for(policy.metadata, args.config, args.policy)
    summary = held_out_evaluation(
        policy.actor, config, episodes=args.episodes, facing_goal=args.facing_goal, progress=True
    )
    summary["policy"] = {"path": str(args.policy), "content_hash": policy.content_hash}
    print(_format_summary(summary))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
        print(f"-> {args.out}")
    return 0


def _config_for(metadata: dict[str, Any], config_path: Path | None, folder: Path) -> Any:
    """The training configuration of a policy: from ``--config`` or its ``policy.json``."""
    from study.config import build
    from study.policy.config import TrainingConfig, load_training_config, validate

    if config_path is not None:
        return load_training_config(config_path)
    if "config" not in metadata:
        raise PolicyError(
            f"{folder / METADATA_FILE} holds no training config; pass --config td3.yaml"
        )
    source = str(folder / METADATA_FILE)
    config = build(TrainingConfig, metadata["config"], file=source, path="config")
    validate(config, source)
    return config


def _format_summary(summary: dict[str, Any]) -> str:
    worlds = summary["worlds"]
    lines = [
        f"{summary['episodes']} held-out worlds (seeds {worlds['seed_start']}.., "
        f"{worlds['obstacles']} obstacles, facing_goal_fraction "
        f"{worlds['facing_goal_fraction']}):"
    ]
    for outcome in ("success", "collision", "timeout"):
        s = summary[outcome]
        lines.append(
            f"  {outcome:9s} {s['rate']:6.1%}  ({s['count']}/{summary['episodes']}, "
            f"95% Wilson CI {s['ci_low']:.1%}-{s['ci_high']:.1%})"
        )
    return "\n".join(lines)
