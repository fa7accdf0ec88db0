"""Where a shipped policy lives and what its files are called (no torch import)."""

from __future__ import annotations

from pathlib import Path

DEFAULT_POLICY_DIR = Path(__file__).resolve().parents[2] / "data" / "policy"
ACTOR_FILE = "actor.pt"
METADATA_FILE = "policy.json"
