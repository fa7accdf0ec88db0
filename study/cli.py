"""The ``xvr`` command line: one subcommand per capability.

Each entry of :data:`COMMANDS` names a module with ``add_parser(subparsers)``
that registers its subcommand and sets ``func`` (taking the parsed arguments,
returning an exit code). Every module is imported to build the parser, so
command modules import heavy libraries (torch, matplotlib) inside ``func``.

A :class:`~study.errors.StudyError` ends the command with exit code 2 and its
message as the one-line reason.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from study import __version__
from study.errors import StudyError

COMMANDS: tuple[str, ...] = (
    "study.demo",
    "study.policy.cli",
    "study.design.cli",
    "study.xai.cli",
    "study.server.cli",
    "study.sim.cli",
    "analysis.cli",
    "analysis.power_cli",
)
"""Modules that each contribute one ``xvr`` subcommand (in ``--help`` order)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="xvr",
        description="Run, record and analyse immersive-explainability VR user studies.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module_name in COMMANDS:
        importlib.import_module(module_name).add_parser(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``xvr`` console script."""
    args = build_parser().parse_args(argv)
    try:
        code: int = args.func(args)
    except StudyError as exc:
        end_progress_bars()
        print(f"xvr {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        end_progress_bars()
        print(f"xvr {args.command}: interrupted", file=sys.stderr)
        return 130
    return code


def end_progress_bars() -> None:
    """Close the progress bars an error interrupted, so its message starts on a fresh line.

    A bar left open would have the message printed onto its unfinished line.
    """
    std = sys.modules.get("tqdm.std")  # only if some command drew a bar
    if std is None:
        return
    bars = sorted(getattr(std.tqdm, "_instances", ()), key=lambda b: -abs(getattr(b, "pos", 0)))
    for bar in bars:  # the inner ones first, as they would have ended
        bar.close()
    if bars:
        sys.stderr.write("\r")  # the cursor back to the start of the cleared line
        sys.stderr.flush()


if __name__ == "__main__":
    sys.exit(main())
