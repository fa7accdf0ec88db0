"""The input options several commands share, spelled once: the protocol, the policy, the scenarios.

``--protocol``, ``--policy`` and ``--scenarios`` mean the same in every command
that takes them (``xvr serve``, ``xvr analyze``, ``xvr design``, ``xvr simulate``,
``xvr xai``, ``xvr policy``): a path, and without it the file the project ships
(the command resolves ``None`` to it when it loads the file, unless it passes
its own ``default``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any
from typing import Protocol as TypingProtocol


class TakesArguments(TypingProtocol):
    """An ``argparse`` parser, subparser or argument group."""

    def add_argument(self, *names: Any, **options: Any) -> Any: ...


def add_protocol_option(parser: TakesArguments, *, default: Path | None = None) -> None:
    """``--protocol FILE``: the study protocol YAML."""
    parser.add_argument(
        "--protocol",
        type=Path,
        default=default,
        help="study protocol YAML (default: the shipped one)",
    )


def add_policy_option(parser: TakesArguments, *, default: Path | None = None) -> None:
    """``--policy DIR``: the trained policy's folder."""
    parser.add_argument(
        "--policy", type=Path, default=default, help="policy folder (default: the shipped policy)"
    )


def add_scenarios_option(
    parser: TakesArguments, *, default: Path | None = None, what: str = "scenario file"
) -> None:
    """``--scenarios FILE``: a scenario file; ``what`` says what the command uses it for."""
    parser.add_argument(
        "--scenarios", type=Path, default=default, help=f"{what} (default: the shipped set)"
    )
