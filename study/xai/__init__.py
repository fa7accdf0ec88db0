"""The explanation pipeline: Vanilla-Gradient attributions projected onto scene objects (SPEC 5).

Pure functions in :mod:`study.xai.attribution` (the reference, torch
autograd), the fast live path in :mod:`study.xai.live`, figures in
:mod:`study.xai.figures`. See ``docs/xai.md``.
"""

from study.xai.attribution import (
    GroundTruth,
    ground_truth,
    object_importance,
    postprocess,
    vanilla_gradient,
)
from study.xai.errors import AttributionError
from study.xai.live import BatchExplanation, Explainer, StepExplanation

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
