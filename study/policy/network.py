"""The trained actor as a plain torch module, loadable without SB3's environment.

SB3's TD3 actor is ``mu = Sequential(Linear, ReLU, ..., Linear, Tanh)`` on the
flat observation. :class:`ActorNetwork` holds the same layers (same
``state_dict`` keys as ``model.actor.mu``) and exposes the pre-tanh
activation ``z`` that the attribution differentiates (docs/xai.md).

A shipped policy is a folder with ``actor.pt`` (the state dict) and
``policy.json`` (metadata: architecture, config, seed, versions, evaluation
and the actor's content hash).
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import torch
from torch import nn

from study.errors import PolicyError
from study.policy.files import ACTOR_FILE, DEFAULT_POLICY_DIR, METADATA_FILE

__all__ = [
    "ACTOR_FILE",
    "DEFAULT_POLICY_DIR",
    "METADATA_FILE",
    "PAPER_NET_ARCH",
    "ActorNetwork",
    "LoadedPolicy",
    "load_policy",
    "random_actor",
    "save_policy",
    "state_dict_hash",
]


class ActorNetwork(nn.Module):
    """MLP actor: ``tanh(z(s))`` with ``z`` the last linear layer's output (one per action)."""

    def __init__(self, state_size: int, action_size: int, net_arch: tuple[int, ...]) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = state_size
        for hidden in net_arch:
            layers += [nn.Linear(width, hidden), nn.ReLU()]
            width = hidden
        layers += [nn.Linear(width, action_size), nn.Tanh()]
        self.mu = nn.Sequential(*layers)
        self.state_size = state_size
        self.net_arch = tuple(net_arch)

    def pre_activation(self, states: torch.Tensor) -> torch.Tensor:
        """``z``: the actor's output before the final tanh."""
        return self.mu[:-1](states)

    def forward(self, states: torch.Tensor) -> torch.Tensor:
        """Network actions in [-1, 1] (SB3 convention)."""
        return self.mu(states)


PAPER_NET_ARCH: Final = (256, 128, 64)
"""The paper's hidden layers of the actor and both critics (``td3.yaml``'s ``net_arch``)."""

STATE_SIZE: Final = 17
"""15 pooled lidar sectors and the goal's distance and bearing (docs/navigation.md)."""

ACTION_SIZE: Final = 2
"""Linear and angular velocity."""


def random_actor(seed: int = 0, *, state_size: int = STATE_SIZE) -> ActorNetwork:
    """An untrained actor of the paper's shape, its weights drawn from ``seed``.

    The stand-in for the policy where none is given (``--random-actor``, the
    calibration without a scenario file, tests and benchmarks). Torch's global
    random state is left as it was; the weights are those of
    ``torch.manual_seed(seed)`` followed by ``ActorNetwork(...)``.

    >>> bool(torch.equal(random_actor(3).mu[0].weight, random_actor(3).mu[0].weight))
    True
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return ActorNetwork(state_size, ACTION_SIZE, PAPER_NET_ARCH).eval()


@dataclass(frozen=True)
class LoadedPolicy:
    """A shipped actor with its metadata."""

    actor: ActorNetwork
    metadata: dict[str, Any]
    content_hash: str
    path: Path


def state_dict_hash(state_dict: dict[str, torch.Tensor]) -> str:
    """SHA-256 over the actor's parameters in key order (independent of file layout)."""
    digest = hashlib.sha256()
    for key in sorted(state_dict):
        digest.update(key.encode())
        digest.update(state_dict[key].detach().cpu().contiguous().numpy().tobytes())
    return "sha256:" + digest.hexdigest()


def save_policy(
    folder: Path, actor_state: dict[str, torch.Tensor], metadata: dict[str, Any]
) -> str:
    """Write ``actor.pt`` and ``policy.json`` (with the content hash) into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().clone() for k, v in actor_state.items()}
    buffer = io.BytesIO()
    torch.save(state, buffer)
    (folder / ACTOR_FILE).write_bytes(buffer.getvalue())
    digest = state_dict_hash(state)
    (folder / METADATA_FILE).write_text(
        json.dumps({**metadata, "content_hash": digest}, indent=2, sort_keys=True) + "\n"
    )
    return digest


def load_policy(folder: str | Path = DEFAULT_POLICY_DIR) -> LoadedPolicy:
    """Load a shipped actor; needs no environment and no SB3."""
    folder = Path(folder)
    actor_path, meta_path = folder / ACTOR_FILE, folder / METADATA_FILE
    for path in (actor_path, meta_path):
        if not path.is_file():
            raise PolicyError(
                f"policy file {path} not found; train one with `xvr policy train` "
                "or pass the folder of a shipped policy"
            )
    metadata = json.loads(meta_path.read_text())
    try:
        arch = metadata["architecture"]
        actor = ActorNetwork(arch["state_size"], arch["action_size"], tuple(arch["net_arch"]))
        state = torch.load(actor_path, map_location="cpu", weights_only=True)
        actor.mu.load_state_dict(state)
    except (KeyError, RuntimeError) as exc:
        raise PolicyError(f"{folder}: policy files do not match ({exc})") from exc
    digest = state_dict_hash(actor.mu.state_dict())
    if metadata.get("content_hash") not in (None, digest):
        raise PolicyError(
            f"{folder}: actor.pt does not match the content hash in policy.json; "
            "the file was changed or truncated, restore it from the repository"
        )
    actor.eval()
    return LoadedPolicy(actor=actor, metadata=metadata, content_hash=digest, path=folder)
