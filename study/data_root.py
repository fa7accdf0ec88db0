"""Where xvr writes: ``data/`` for what is recorded and kept, ``reports/`` for what is generated.

By default both are folders of the working directory, side by side (the
repository's own layout, and an installed xvr's in the folder it runs from)::

    data/raw/<study>/<participant>/   recorded sessions (xvr serve, xvr simulate)
    data/ledger/<study>.jsonl         order ledgers (xvr serve, xvr design assign ...)
    data/certs/                       the kept HTTPS certificate (xvr serve --https)
    data/policy/, data/design/        a newly trained policy, new scenarios and orders
    reports/<name>/                   analyses, figures, the demo (xvr analyze, xvr demo, ...)

The environment variable ``XVR_DATA_ROOT`` (``xvr --data-root DIR`` sets it for
the command and every process it starts) names another data root; everything
of that run then goes under it, reports included (``DIR/reports/``), so one
folder keeps an experiment, or a test, apart. Nothing is ever written inside
the installed package: the shipped files it reads are :mod:`study.shipped`.

In the repository the data root is ``data/`` at the top, where ``policy/`` and
``design/`` are the shipped artefacts themselves, so regenerating them there
updates what the wheel ships (docs/data-format.md).
"""

from __future__ import annotations

import os
from pathlib import Path

ENVIRONMENT_VARIABLE = "XVR_DATA_ROOT"
DEFAULT = Path("data")
DEFAULT_REPORTS = Path("reports")


def _chosen() -> Path | None:
    value = os.environ.get(ENVIRONMENT_VARIABLE, "").strip()
    return Path(value) if value else None


def root() -> Path:
    """``$XVR_DATA_ROOT`` if set and not blank, else ``data`` (relative to the cwd)."""
    return _chosen() or DEFAULT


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
    """Generated output (analyses, figures, contact sheets, the demo): ``reports`` beside
    ``data`` in the cwd, or ``reports`` inside a data root chosen with ``XVR_DATA_ROOT``."""
    chosen = _chosen()
    return chosen / "reports" if chosen is not None else DEFAULT_REPORTS


def policy() -> Path:
    """Where ``xvr policy train`` writes a policy."""
    return root() / "policy"


def design() -> Path:
    """Where ``xvr design generate`` and ``xvr design orders`` write."""
    return root() / "design"
