"""The explanation pipeline: Vanilla-Gradient attributions onto scene objects (docs/xai.md).

Pure functions in :mod:`study.xai.attribution` (the reference, torch
autograd), the fast live path in :mod:`study.xai.live`, figures in
:mod:`study.xai.figures`. See ``docs/xai.md``.

The names below load their module on first use (PEP 562), so importing a
light submodule such as :mod:`study.xai.cli` does not pull in torch and scipy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from study.xai.attribution import (
        GroundTruth,
        ground_truth,
        object_importance,
        postprocess,
        vanilla_gradient,
    )
    from study.xai.errors import AttributionError
    from study.xai.live import BatchExplanation, Explainer, StepExplanation

_SOURCES: dict[str, str] = {
    "AttributionError": "study.xai.errors",
    "BatchExplanation": "study.xai.live",
    "Explainer": "study.xai.live",
    "GroundTruth": "study.xai.attribution",
    "StepExplanation": "study.xai.live",
    "ground_truth": "study.xai.attribution",
    "object_importance": "study.xai.attribution",
    "postprocess": "study.xai.attribution",
    "vanilla_gradient": "study.xai.attribution",
}

__all__ = [
    "AttributionError",
    "BatchExplanation",
    "Explainer",
    "GroundTruth",
    "StepExplanation",
    "ground_truth",
    "object_importance",
    "postprocess",
    "vanilla_gradient",
]


def __getattr__(name: str) -> Any:
    if name not in _SOURCES:
        raise AttributeError(f"module 'study.xai' has no attribute {name!r}")
    return getattr(importlib.import_module(_SOURCES[name]), name)
