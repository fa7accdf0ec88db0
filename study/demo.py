"""``xvr demo``: the main job on embedded defaults, no headset needed.

1. ``xvr simulate``: the real server and 24 virtual headsets over loopback
   sockets record a complete simulated study with the shipped protocol,
   policy and scenario set;
2. ``xvr analyze``: the paper's tables, figures, results and report from it.

Everything goes to ``reports/demo/`` (``DIR/reports/demo/`` with ``--data-root DIR``):
``raw/demo/`` the recorded data, the rest the analysis. The folder is
the demo's own: a rerun replaces the previous demo's output, and refuses to
touch a folder it did not make.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from study import data_root
from study.errors import StudyError

MARKER = ".xvr-demo"
"""File that marks a folder as demo output, which a rerun may replace."""


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "demo", help="simulate a 24-participant study and analyse it (no headset needed)"
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="output folder (default: reports/demo)"
    )
    parser.add_argument("--participants", type=int, default=24, help="simulated participants")
    parser.add_argument(
        "--seed", type=int, default=None, help="seed of the simulated participants (xvr simulate's)"
    )
    parser.set_defaults(func=run)


def prepare_output(out: Path) -> None:
    """Make ``out`` an empty demo folder; replace only a folder an earlier demo made."""
    if out.exists():
        if not (out / MARKER).is_file():
            raise StudyError(
                f"{out} exists and was not made by xvr demo; pass another --out "
                "or move the folder away (the demo never writes over other data)"
            )
        shutil.rmtree(out)
    out.mkdir(parents=True)
    (out / MARKER).write_text("output of xvr demo; a rerun replaces this folder\n")


def run(args: argparse.Namespace) -> int:
    from study.cli import main

    out = args.out or data_root.reports() / "demo"
    prepare_output(out)
    raw = out / "raw" / "demo"  # xvr simulate names the study folder after the study
    seed = [] if args.seed is None else ["--seed", str(args.seed)]
    steps = [
        ["simulate", "--study", "demo", "--participants", str(args.participants),
         *seed, "--out", str(raw)],
        ["analyze", str(raw), "--out", str(out)],
    ]  # fmt: skip
    for step in steps:
        print(f"xvr demo: xvr {' '.join(step)}", flush=True)
        code = main(step)
        if code:
            return code
    print(f"xvr demo: done; open {out / 'report.pdf'}")
    return 0
