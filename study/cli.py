"""The ``xvr`` command line: one subcommand per capability.

Each entry of :data:`COMMANDS` names a module with ``add_parser(subparsers)``
that registers its subcommand and sets ``func`` (taking the parsed arguments,
returning an exit code). Every module is imported to build the parser, so
command modules import heavy libraries (torch, matplotlib) inside ``func``.

A :class:`~study.errors.StudyError` ends the command with exit code 2 and its
message as the one-line reason. ``--data-root DIR`` sets ``XVR_DATA_ROOT`` for
the command and every process it starts (:mod:`study.data_root`).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from study import __version__, data_root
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
    parser.add_argument(
        "--version",
        action=VersionAction,
        help="print the package version, the headset protocol's version and the content "
        "hashes of the shipped study protocol and policy, then exit",
    )
    parser.add_argument(
        "--data-root",
        type=Path,
        default=None,
        metavar="DIR",
        help="the folder everything xvr writes goes under: raw/, ledger/, certs/, reports/ "
        f"(default: ${data_root.ENVIRONMENT_VARIABLE}, else ./data)",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module_name in COMMANDS:
        importlib.import_module(module_name).add_parser(subparsers)
    return parser


def version_lines() -> list[str]:
    """What ``xvr --version`` prints: what a recorded session's ``session.json`` is compared to.

    The policy's hash is the one ``policy.json`` records (no torch import);
    loading the policy checks ``actor.pt`` against it.
    """
    import json

    from study.policy.files import DEFAULT_POLICY_DIR, METADATA_FILE
    from study.protocol import load_protocol
    from study.server.codec import PROTOCOL_VERSION

    protocol = load_protocol()
    policy = json.loads((DEFAULT_POLICY_DIR / METADATA_FILE).read_text(encoding="utf-8"))
    return [
        f"xvr {__version__}",
        f"headset protocol {PROTOCOL_VERSION}",
        f"study protocol {protocol.name} {protocol.content_hash}",
        f"shipped policy {policy['content_hash']}",
    ]


class VersionAction(argparse.Action):
    """``--version``: computed when asked, so other commands do not load the protocol for it."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, help=str(kwargs.get("help")))

    def __call__(self, parser: argparse.ArgumentParser, *_: object) -> None:
        print("\n".join(version_lines()))
        parser.exit()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``xvr`` console script."""
    args = build_parser().parse_args(argv)
    try:
        with data_root_set_to(args.data_root):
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


@contextmanager
def data_root_set_to(folder: Path | None) -> Iterator[None]:
    """``XVR_DATA_ROOT`` set to ``folder`` (if given) while a command runs, then restored.

    Refuses a data root that is a file, before the command writes anything.
    """
    variable = data_root.ENVIRONMENT_VARIABLE
    before = os.environ.get(variable)
    if folder is not None:
        os.environ[variable] = str(folder)
    try:
        root = data_root.root()
        if root.exists() and not root.is_dir():
            source = "--data-root" if folder is not None else variable
            raise StudyError(f"{source} {root} is a file; pass a folder (it is created if missing)")
        yield
    finally:
        if before is None:
            os.environ.pop(variable, None)
        else:
            os.environ[variable] = before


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
