"""Vanilla-Gradient attributions, their normalisation and their mapping onto objects (docs/xai.md).

The four steps of the paper's explanation pipeline, each a pure function:

1. :func:`vanilla_gradient`: ``g = d out_v / d s`` for the linear-velocity
   output of the actor (torch autograd; the reference implementation).
2. :func:`postprocess`: Eq. 2, ``g* = (|g| - min|g|) / (max|g| - min|g|)``
   per state over the 15 lidar entries.
3. :func:`object_importance`: each object's importance from ``g*`` and the
   full lidar scan (modes ``argmin`` and ``sector``).
4. :func:`ground_truth`: importance to a ranking with ties made explicit.

State layout (docs/navigation.md): ``s = [L (15), G (2)]``; ``g[..., :15]`` is the lidar
part that is projected, ``g[..., 15:]`` the goal part, kept for Fig. 5.

>>> import numpy as np
>>> g_star, degenerate = postprocess(np.array([0.5, -2.0, 1.0]))
>>> g_star.tolist(), degenerate
([0.0, 1.0, 0.3333333333333333], False)
>>> # 4 rays in 2 sectors: sector 0 holds rays 3 and 0, sector 1 rays 1 and 2.
>>> object_importance(
...     np.array([1.0, 0.25]), np.array([1.0, 2.0, 3.0, 0.5]), np.array([0, 0, 1, 1]), 3
... ).tolist()
[0.25, 1.0, 0.0]
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass
from typing import Literal, TypeVar

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from scipy.stats import rankdata

from study.nav.geometry import NO_HIT
from study.nav.sensing import pooled_ray_index, sector_ray_index
from study.nav.settings import NavSettings
from study.policy.network import ActorNetwork
from study.protocol import AttributionMethod, AttributionSettings, default_nav_settings
from study.xai.errors import AttributionError

Output = Literal["pre_tanh", "tanh", "velocity"]
MappingMode = Literal["argmin", "sector"]
OUTPUTS: tuple[Output, ...] = ("pre_tanh", "tanh", "velocity")
MAPPING_MODES: tuple[MappingMode, ...] = ("argmin", "sector")
MAPPING_CHUNK = 256
"""States mapped at a time in a batch: keeps the gathered scans in cache (a speed detail only)."""
LINEAR_VELOCITY = 0
"""Index of the linear velocity among the actor's outputs (the one explained)."""
assert NO_HIT == -1, "object_importance drops NO_HIT rays by indexing an extra last slot"

Number = TypeVar("Number", float, NDArray[np.floating], torch.Tensor)
Real = TypeVar("Real", float, NDArray[np.floating])


def affine_from_unit(a: Number, low: float, high: float) -> Number:
    """Map a network action component in [-1, 1] to [low, high]: ``low + (a + 1) / 2 (high - low)``.

    Works on floats, numpy arrays and torch tensors alike (the
    network acts in [-1, 1]^2 and is mapped affinely to (v, omega)).
    """
    return low + (a + 1.0) / 2.0 * (high - low)


def sech_squared(z: Real) -> Real:
    """``tanh'(z) = sech^2 z`` without the cancellation of ``1 - tanh^2 z``.

    ``1 - tanh(z)**2`` is exactly 0 in float64 once ``|z| > 19`` (tanh rounds
    to 1), although the true value is ``4 e^{-2|z|}`` > 0. The form
    ``4 e^{-2|z|} / (1 + e^{-2|z|})^2`` has no subtraction, so it keeps full
    relative precision until ``e^{-2|z|}`` itself underflows (``|z| > 372``
    in float64). Floats use ``math``, arrays numpy (float64 recommended).

    >>> sech_squared(0.0), sech_squared(20.0) > 0, 1 - math.tanh(20.0) ** 2
    (1.0, True, 0.0)
    """
    if isinstance(z, float | int):
        e = math.exp(-2.0 * abs(z))
        return 4.0 * e / (1.0 + e) ** 2
    e = np.exp(-2.0 * np.abs(z))
    result: Real = 4.0 * e / (1.0 + e) ** 2
    return result


def vanilla_gradient(
    actor: ActorNetwork,
    states: ArrayLike,
    *,
    output: Output = "pre_tanh",
    settings: NavSettings | None = None,
) -> NDArray[np.float32]:
    """The gradient of the actor's linear-velocity output with respect to the state.

    Parameters
    ----------
    actor
        The policy's actor; ``actor.pre_activation`` gives ``z``, ``actor(s)``
        gives ``tanh(z)``.
    states
        One state (17,) or a batch (N, 17).
    output
        What is differentiated: ``"pre_tanh"`` the activation ``z_v`` (for
        ``g*``: tanh saturates to an exactly zero float32 gradient),
        ``"tanh"`` the network action ``a_v = tanh(z_v)``, or ``"velocity"``
        the physical ``v`` in m/s (raw ``g`` for the distribution figure).
    settings
        Action limits for ``"velocity"``; the shipped protocol's by default.

    Returns
    -------
    numpy.ndarray
        float32 gradient of the same shape as ``states``.

    Notes
    -----
    Eq. 1 of the paper before the restriction to the lidar entries:

    .. math:: g = \\partial \\pi(s)_v / \\partial s

    with :math:`\\pi(s)_v` one of :math:`z_v`, :math:`a_v = \\tanh z_v` or
    :math:`v = v_{min} + (a_v + 1) / 2 \\, (v_{max} - v_{min})`. The three differ
    per state by the positive factors :math:`1 - a_v^2` and
    :math:`(v_{max} - v_{min}) / 2`, so Eq. 2 maps all three to the same ``g*``.
    Each output depends on its own state only, so one backward pass of the
    batch sum gives every state's gradient.
    """
    if output not in OUTPUTS:
        raise AttributionError(f"output must be one of {list(OUTPUTS)}, got {output!r}")
    array = np.asarray(states, dtype=np.float32)
    state_size = actor.state_size
    if array.shape[-1:] != (state_size,) or array.ndim > 2:
        raise AttributionError(
            f"states must have shape ({state_size},) or (N, {state_size}), got {array.shape}"
        )
    batch = torch.from_numpy(array.reshape(-1, state_size).copy()).requires_grad_(True)
    with torch.enable_grad():
        if output == "pre_tanh":
            explained = actor.pre_activation(batch)[:, LINEAR_VELOCITY]
        else:
            explained = actor(batch)[:, LINEAR_VELOCITY]
            if output == "velocity":
                limits = (settings or default_nav_settings()).action
                explained = affine_from_unit(explained, limits.v_min, limits.v_max)
        (gradient,) = torch.autograd.grad(explained.sum(), batch)
    result: NDArray[np.float32] = gradient.numpy().reshape(array.shape)
    return result


def postprocess(g_lidar: ArrayLike) -> tuple[NDArray[np.floating], bool | NDArray[np.bool_]]:
    """Eq. 2 per state: the lidar attributions rescaled to [0, 1] by magnitude.

    Parameters
    ----------
    g_lidar
        The lidar part of the gradient, one state (15,) or a batch (N, 15).

    Returns
    -------
    g_star
        Same shape and float dtype as ``g_lidar``, values in [0, 1]; the
        largest magnitude maps to exactly 1, the smallest to exactly 0.
    degenerate
        ``True`` (a bool, or a bool array (N,) for a batch) where
        ``max|g| == min|g|`` or ``g`` is not finite; that state's ``g*`` is
        all zeros, never NaN.

    Notes
    -----
    .. math:: g^* = \\frac{|g| - \\min |g|}{\\max |g| - \\min |g|}
    """
    magnitude = np.abs(np.asarray(g_lidar))
    if magnitude.dtype.kind != "f":
        magnitude = magnitude.astype(np.float64)
    if magnitude.ndim == 1:  # the live path: one state, scalar arithmetic is faster
        low, high = magnitude.min(), magnitude.max()
        span = high - low
        if 0 < span < np.inf:  # False for NaN
            magnitude -= low  # in place: np.abs made a new array
            magnitude /= span
            return magnitude, False
        return np.zeros_like(magnitude), True
    low = magnitude.min(axis=-1, keepdims=True)
    span = magnitude.max(axis=-1, keepdims=True) - low
    usable = (span > 0) & (span < np.inf)
    with np.errstate(invalid="ignore"):
        g_star = np.where(usable, (magnitude - low) / np.where(usable, span, 1), 0).astype(
            magnitude.dtype, copy=False
        )
    degenerate = ~usable[..., 0]
    return g_star, bool(degenerate) if degenerate.ndim == 0 else degenerate


def object_importance(
    g_star: ArrayLike,
    distances: ArrayLike,
    hit_index: ArrayLike,
    n_objects: int,
    *,
    mode: MappingMode = "argmin",
) -> NDArray[np.floating]:
    """Per-object importance: the sector scores ``g*`` carried to the objects the rays hit.

    Parameters
    ----------
    g_star
        Normalised sector scores, one state (S,) or a batch (N, S).
    distances, hit_index
        The full lidar scan, (R,) or (N, R) with R a multiple of S: per-ray
        distance and the hit object's index in the scene's obstacle tuple
        (``study.nav.geometry.NO_HIT`` = -1 where nothing is hit).
    n_objects
        Number of obstacles in the scene.
    mode
        ``"argmin"`` (the paper's): sector k's score goes to the object hit
        by the sector's shortest ray (ties: the ray nearest the sector
        centre, :func:`study.nav.sensing.pooled_ray_index`). ``"sector"``:
        to every object hit by any ray of sector k.

    Returns
    -------
    numpy.ndarray
        (n_objects,) or (N, n_objects), in [0, 1]; objects not hit get 0.

    Notes
    -----
    .. math:: I_o = \\max_{k \\in K_o} g^*_k

    where :math:`K_o` holds the sectors whose chosen ray (``argmin``) or any
    ray (``sector``) hits object ``o``, and :math:`I_o = 0` if :math:`K_o`
    is empty.
    """
    scores = np.asarray(g_star)
    distances = np.asarray(distances)
    hit_index = np.asarray(hit_index)
    _check_mapping_inputs(scores, distances, hit_index, n_objects, mode)
    sectors = scores.shape[-1]
    dtype = scores.dtype if scores.dtype.kind == "f" else np.dtype(np.float64)
    # NO_HIT (-1) indexes an extra last slot per state, which is then dropped.
    if mode == "argmin" and scores.ndim == 1:  # the live path: one state
        importance = np.zeros(n_objects + 1, dtype=dtype)
        np.maximum.at(importance, hit_index[pooled_ray_index(distances, sectors)], scores)
        return importance[:n_objects]
    rows = int(np.prod(scores.shape[:-1]))
    flat_scores = scores.reshape(rows, sectors)
    flat_distances = distances.reshape(rows, distances.shape[-1])
    flat_hits = hit_index.reshape(rows, hit_index.shape[-1])
    importance = np.zeros((rows, n_objects + 1), dtype=dtype)
    for start in range(0, rows, MAPPING_CHUNK):
        chunk = slice(start, start + MAPPING_CHUNK)
        _map_onto(
            importance[chunk], flat_scores[chunk], flat_distances[chunk], flat_hits[chunk], mode
        )
    return importance[:, :n_objects].reshape((*scores.shape[:-1], n_objects))


def _map_onto(
    importance: NDArray[np.floating],
    scores: NDArray[np.floating],
    distances: NDArray[np.float64],
    hit_index: NDArray[np.integer],
    mode: MappingMode,
) -> None:
    """Max-accumulate (rows, S) scores into (rows, n_objects + 1) ``importance`` in place."""
    sectors = scores.shape[-1]
    if mode == "argmin":
        hits = np.take_along_axis(hit_index, pooled_ray_index(distances, sectors), axis=-1)
        values = scores
    else:
        index = sector_ray_index(distances.shape[-1], sectors)
        hits = hit_index[:, index].reshape(len(scores), index.size)
        values = np.repeat(scores, index.shape[1], axis=1)
    np.maximum.at(importance, (np.arange(len(hits))[:, None], hits), values)


def _check_mapping_inputs(
    scores: NDArray[np.generic],
    distances: NDArray[np.generic],
    hit_index: NDArray[np.generic],
    n_objects: int,
    mode: str,
) -> None:
    if mode not in MAPPING_MODES:
        raise AttributionError(f"mode must be one of {list(MAPPING_MODES)}, got {mode!r}")
    if distances.shape != hit_index.shape:
        raise AttributionError(
            f"distances {distances.shape} and hit_index {hit_index.shape} must have one shape"
        )
    if scores.ndim == 0 or distances.shape[:-1] != scores.shape[:-1]:
        raise AttributionError(
            f"g_star {scores.shape} and the scan {distances.shape} must agree on the batch "
            "shape: one state (S,) with (R,), or N states (N, S) with (N, R)"
        )
    if distances.shape[-1] % scores.shape[-1]:
        raise AttributionError(
            f"the scan's {distances.shape[-1]} rays do not divide into {scores.shape[-1]} sectors"
        )
    if hit_index.dtype.kind not in "iu":
        raise AttributionError(f"hit_index must hold integers, got {hit_index.dtype}")
    if hit_index.size and (hit_index.min() < NO_HIT or hit_index.max() >= n_objects):
        raise AttributionError(
            f"hit_index must be in [{NO_HIT}, {n_objects - 1}] for {n_objects} objects, got "
            f"[{hit_index.min()}, {hit_index.max()}]"
        )


@dataclass(frozen=True)
class GroundTruth:
    """The ground-truth ranking of a trial's objects (docs/xai.md).

    Attributes
    ----------
    object_ids
        The objects, in the order the importance was given.
    importance
        Importance per object, aligned with ``object_ids``.
    ranking
        Ids, most important first; tied objects keep their ``object_ids`` order.
    ranks
        Rank per object aligned with ``object_ids``, 1 = most important, tied
        objects share the average of their ranks (the form Kendall's tau-b takes).
    tied_groups
        Groups of two or more objects with exactly equal importance, most
        important group first, each in ``object_ids`` order.
    constant
        All objects are equally important: no ranking exists and the trial's
        score is NaN (reported, never imputed).
    """

    object_ids: tuple[str, ...]
    importance: tuple[float, ...]
    ranking: tuple[str, ...]
    ranks: tuple[float, ...]
    tied_groups: tuple[tuple[str, ...], ...]
    constant: bool

    def rank_of(self, object_id: str) -> float:
        """The (average) rank of ``object_id``."""
        return self.ranks[self.object_ids.index(object_id)]


def ground_truth(importance: ArrayLike, object_ids: tuple[str, ...] | list[str]) -> GroundTruth:
    """Turn per-object importance into the ground-truth ranking, ties explicit.

    Parameters
    ----------
    importance
        (n_objects,) finite values, larger = more important (exact equality
        is a tie: importance values are copies of sector scores, so equal
        ones are genuinely equal).
    object_ids
        The objects' ids, aligned with ``importance``.

    Notes
    -----
    Ranks are the average ranks of the descending order,

    .. math:: r_o = 1 + \\#\\{p : I_p > I_o\\} + (\\#\\{p \\ne o : I_p = I_o\\}) / 2,

    which is what ``scipy.stats.rankdata(-I, method="average")`` computes.

    Examples
    --------
    >>> truth = ground_truth([0.0, 1.0, 0.0, 0.5], ["o1", "o2", "o3", "o4"])
    >>> truth.ranking, truth.ranks, truth.tied_groups
    (('o2', 'o4', 'o1', 'o3'), (3.5, 1.0, 3.5, 2.0), (('o1', 'o3'),))
    """
    values = np.asarray(importance, dtype=np.float64)
    ids = tuple(object_ids)
    if values.shape != (len(ids),):
        raise AttributionError(
            f"importance {values.shape} must have one value per object id ({len(ids)} ids)"
        )
    if len(set(ids)) != len(ids):
        raise AttributionError(f"object ids must be unique, got {list(ids)}")
    if not np.all(np.isfinite(values)):
        raise AttributionError(f"importance must be finite, got {values.tolist()}")
    order = np.argsort(-values, kind="stable")
    ranks = rankdata(-values, method="average")
    groups: list[tuple[str, ...]] = []
    for value in dict.fromkeys(values[order].tolist()):
        members = tuple(ids[i] for i in order if values[i] == value)
        if len(members) > 1:
            groups.append(members)
    return GroundTruth(
        object_ids=ids,
        importance=tuple(values.tolist()),
        ranking=tuple(ids[i] for i in order),
        ranks=tuple(float(r) for r in ranks),
        tied_groups=tuple(groups),
        constant=len(ids) > 0 and bool(np.all(values == values[0])),
    )


# --- attribution methods beyond Vanilla Gradient (docs/xai.md) --------------------------------

METHODS: tuple[AttributionMethod, ...] = typing.get_args(AttributionMethod)


def smoothgrad_noise(settings: AttributionSettings, state_size: int) -> NDArray[np.float32]:
    """The SmoothGrad noise draws ``(samples, state_size)``: N(0, noise_sd^2), fixed by ``seed``.

    Every state gets the same draws, so an explanation is a function of the
    state alone (the server, the generator and a replay agree).
    """
    rng = np.random.default_rng(settings.seed)
    return rng.normal(0.0, settings.noise_sd, (settings.samples, state_size)).astype(np.float32)


def integration_points(steps: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gauss-Legendre ``(alphas, weights)`` on [0, 1] (captum's default ``gausslegendre``)."""
    nodes, weights = np.polynomial.legendre.leggauss(steps)
    return 0.5 * (nodes + 1.0), 0.5 * weights


def ig_baseline(
    states: NDArray[np.float32], baseline: Literal["free_space", "zeros"], lidar_size: int
) -> NDArray[np.float32]:
    """The Integrated-Gradients baseline of each state (same shape).

    ``free_space``: every lidar reading at full range (1.0: nothing seen), the
    goal entries as in the state (so they get no attribution); ``zeros``: the
    zero state.
    """
    if baseline == "zeros":
        return np.zeros_like(states)
    if baseline != "free_space":
        raise AttributionError(f"baseline must be 'free_space' or 'zeros', got {baseline!r}")
    result = np.array(states, dtype=np.float32, copy=True)
    result[..., :lidar_size] = 1.0
    return result


def method_attribution(
    actor: ActorNetwork,
    states: ArrayLike,
    settings: AttributionSettings | None = None,
    *,
    lidar_size: int = 15,
) -> NDArray[np.float32]:
    """The reference (torch autograd) attribution of ``z_v`` by the settings' method, (N, 17).

    ``vanilla_gradient``: :func:`vanilla_gradient`. ``smoothgrad``: the mean
    of the gradient at ``s + eps_i`` over :func:`smoothgrad_noise`.
    ``integrated_gradients``: ``(s - b) * sum_k w_k grad(b + alpha_k (s - b))``
    with :func:`integration_points` and :func:`ig_baseline`. The live path
    (:class:`study.xai.live.Explainer`) computes the same without torch.
    """
    settings = settings or AttributionSettings()
    array = np.asarray(states, dtype=np.float32)
    single = array.ndim == 1
    batch = array.reshape(-1, actor.state_size)
    if settings.method == "vanilla_gradient":
        result = vanilla_gradient(actor, batch)
    elif settings.method == "smoothgrad":
        noise = smoothgrad_noise(settings, actor.state_size)
        noisy = (batch[:, None, :] + noise[None]).reshape(-1, actor.state_size)
        result = vanilla_gradient(actor, noisy).reshape(len(batch), len(noise), -1).mean(axis=1)
    elif settings.method == "integrated_gradients":
        alphas, weights = integration_points(settings.steps)
        base = ig_baseline(batch, settings.baseline, lidar_size)
        path = base[:, None, :] + alphas[None, :, None].astype(np.float32) * (batch - base)[:, None]
        grads = vanilla_gradient(actor, path.reshape(-1, actor.state_size).astype(np.float32))
        grads = grads.reshape(len(batch), len(alphas), -1).astype(np.float64)
        result = ((grads * weights[None, :, None]).sum(axis=1) * (batch - base)).astype(np.float32)
    else:
        raise AttributionError(f"method must be one of {list(METHODS)}, got {settings.method!r}")
    return result[0] if single else result
