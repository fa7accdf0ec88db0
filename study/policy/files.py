"""Where a shipped policy lives and what its files are called (no torch import)."""

from __future__ import annotations

from study.shipped import POLICY_DIR

DEFAULT_POLICY_DIR = POLICY_DIR
ACTOR_FILE = "actor.pt"
METADATA_FILE = "policy.json"
