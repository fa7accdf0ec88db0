"""The one folder everything xvr writes goes under: recorded data, ledgers, certificates, reports.

``data/`` in the working directory unless the environment variable
``XVR_DATA_ROOT`` names another folder; ``xvr --data-root DIR`` sets that
variable for the command (and so for every process it starts). Nothing is
ever written inside the installed package: the shipped files it reads are
:mod:`study.shipped`. Inside the root (docs/data-format.md)::

    raw/<study>/<participant>/   recorded sessions (xvr serve, xvr simulate)
    ledger/<study>.jsonl         order ledgers (xvr serve, xvr design assign ...)
    certs/                       the kept HTTPS certificate (xvr serve --https)
    reports/<name>/              analyses, figures, the demo (xvr analyze, xvr demo, ...)
    policy/, design/             a newly trained policy, new scenarios and orders

In the repository the root is ``data/`` at the top, where ``policy/`` and
``design/`` are the shipped artefacts themselves, so regenerating them there
updates what the wheel ships.
"""

from __future__ import annotations

import os
from pathlib import Path

ENVIRONMENT_VARIABLE = "XVR_DATA_ROOT"
DEFAULT = Path("data")


def root() -> Path:
    """``$XVR_DATA_ROOT`` if set and not blank, else ``data`` (relative to the cwd)."""
    value = os.environ.get(ENVIRONMENT_VARIABLE, "").strip()
    return Path(value) if value else DEFAULT


def raw() -> Path:
    """Recorded sessions, one folder per study."""
    return root() / "raw"


def ledgers() -> Path:
    """The order ledgers, one JSON-lines file per study."""
    return root() / "ledger"


def certificates() -> Path:
    """The kept self-signed HTTPS certificate and key."""
    return root() / "certs"


def reports() -> Path:
    """Generated output: analyses, figures, contact sheets, the demo."""
    return root() / "reports"


def policy() -> Path:
    """Where ``xvr policy train`` writes a policy."""
    return root() / "policy"


def design() -> Path:
    """Where ``xvr design generate`` and ``xvr design orders`` write."""
    return root() / "design"
