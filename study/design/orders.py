"""Counterbalancing: block orders, scenario sets per condition and trial order per participant.

Block orders
    :func:`block_orders` lists all ``n!`` orders of the protocol's conditions
    so that every run of ``n`` consecutive participants (1-4, 5-8, ...) gets
    a Williams square: each condition once in each block position, and each
    condition directly after each other condition once (first-order
    carry-over balanced). The 24 orders of 4 conditions split into exactly 6
    such squares; the listing is the first partition found by an exact-cover
    search over the permutations in lexicographic order, each square's rows in
    lexicographic order. Where no Williams partition exists (odd ``n``) the
    runs are Latin squares, and beyond 4 conditions the listing is plain
    lexicographic. Participant ``p`` (from 1) gets order ``(p - 1) mod n!``,
    so orders repeat in cycles of 24 beyond 24 participants, and a study that
    stops at any multiple of 4 is balanced for position and carry-over.
Scenario sets
    :func:`set_assignment` gives each condition one of the ``n`` scenario sets.
    The assignments of the ``n!`` order indices (:func:`set_square`) form a
    Latin square in every run of ``n`` consecutive participants (1-4, 5-8, ...):
    within each run every set meets every condition once, so after every
    ``n``-th participant sets and conditions are balanced, and across a cycle
    of 24 each set meets each condition 6 times. Among such squares the
    listing is the first, in a depth-first search over permutations in
    lexicographic order, that also shows each set ``(n - 1)!`` times in each
    block position over the cycle (6 of 24 for 4 conditions). Where no such
    listing exists (2 conditions) the search drops the position constraint.
Trial order
    Within each block the set's 12 scenarios are shuffled by
    ``numpy.random.default_rng(SeedSequence([study_seed, p]))``, one
    permutation per block in block order. The two training scenarios come first,
    in file order.

>>> [block_order(p)[0] for p in (1, 2, 3, 4)], block_order(25) == block_order(1)
(['None', 'XAI', 'Lidar', 'XAI+Lidar'], True)
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import cache
from typing import NamedTuple

import numpy as np

from study.design.errors import DesignError
from study.design.scenario_file import ScenarioSet
from study.protocol import load_protocol


class BlockPlan(NamedTuple):
    """One block of a participant's session."""

    position: int
    condition: str
    scenario_set: int
    scenario_ids: tuple[str, ...]


@dataclass(frozen=True)
class ParticipantPlan:
    """What the session controller runs for one participant: training first, then the blocks."""

    number: int
    """The participant number (7 for ``P007``)."""
    study_seed: int
    order_index: int
    training: tuple[str, ...]
    blocks: tuple[BlockPlan, ...]

    @property
    def trial_ids(self) -> tuple[str, ...]:
        """Every scenario id in session order, training first."""
        return self.training + tuple(i for block in self.blocks for i in block.scenario_ids)


MAX_SQUARE_SEARCH_CONDITIONS = 4
"""Above this many conditions :func:`block_orders` is lexicographic (the search would be slow)."""


@cache
def block_orders(n_conditions: int) -> tuple[tuple[int, ...], ...]:
    """All orders of ``n_conditions`` condition indices, listed in squares (module notes)."""
    orders = tuple(itertools.permutations(range(n_conditions)))
    if n_conditions > MAX_SQUARE_SEARCH_CONDITIONS:
        return orders
    for carry_over in (True, False):
        squares = _partition_into_squares(orders, carry_over_balanced=carry_over)
        if squares is not None:
            return tuple(row for square in squares for row in square)
    return orders


def is_latin(rows: tuple[tuple[int, ...], ...]) -> bool:
    """Each condition once in each position."""
    return all(len({row[k] for row in rows}) == len(rows) for k in range(len(rows[0])))


def is_carry_over_balanced(rows: tuple[tuple[int, ...], ...]) -> bool:
    """Each condition directly followed by each other condition exactly once."""
    pairs = [(row[k], row[k + 1]) for row in rows for k in range(len(row) - 1)]
    n = len(rows[0])
    return len(pairs) == n * (n - 1) and len(set(pairs)) == len(pairs)


def _partition_into_squares(
    orders: tuple[tuple[int, ...], ...], *, carry_over_balanced: bool
) -> list[tuple[tuple[int, ...], ...]] | None:
    """Split ``orders`` into n-row Latin (optionally Williams) squares: exact cover, or None."""
    n = len(orders[0])
    squares = [
        rows
        for rows in itertools.combinations(orders, n)
        if is_latin(rows) and (not carry_over_balanced or is_carry_over_balanced(rows))
    ]
    chosen: list[tuple[tuple[int, ...], ...]] = []
    used: set[tuple[int, ...]] = set()

    def extend() -> bool:
        first = next((o for o in orders if o not in used), None)
        if first is None:
            return True
        for rows in squares:
            if rows[0] == first and used.isdisjoint(rows):
                chosen.append(rows)
                used.update(rows)
                if extend():
                    return True
                chosen.pop()
                used.difference_update(rows)
        return False

    return chosen if extend() else None


def _check_positive_int(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise DesignError(f"{name} must be a whole number from 1, got {value!r}")
    return int(value)


def order_index(number: int, n_conditions: int) -> int:
    """Index into :func:`block_orders` of participant ``number`` (from 1)."""
    p = _check_positive_int(number, "participant number")
    return (p - 1) % math.factorial(n_conditions)


@cache
def _protocol_conditions() -> tuple[str, ...]:
    return tuple(c.name for c in load_protocol().conditions)


def block_order(number: int, conditions: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """Condition names in block order for participant ``number`` (the shipped protocol's by
    default)."""
    names = conditions or _protocol_conditions()
    order = block_orders(len(names))[order_index(number, len(names))]
    return tuple(names[c] for c in order)


@cache
def set_square(n_conditions: int) -> tuple[tuple[int, ...], ...]:
    """Set index (from 0) per condition index, for each order index (see the module notes)."""
    square = _search_square(n_conditions, balance_positions=True)
    if square is None:
        square = _search_square(n_conditions, balance_positions=False)
    assert square is not None, "a cyclic Latin square always exists"
    return square


def _search_square(
    n_conditions: int, *, balance_positions: bool
) -> tuple[tuple[int, ...], ...] | None:
    """Depth-first search, candidates in lexicographic order; ``None`` if none exists."""
    orders = block_orders(n_conditions)
    candidates = tuple(itertools.permutations(range(n_conditions)))
    per_position = len(orders) // n_conditions
    positions = np.arange(n_conditions)
    chosen: list[tuple[int, ...]] = []
    seen = np.zeros((n_conditions, n_conditions), dtype=int)  # block position x set

    def fits(sets: tuple[int, ...]) -> bool:
        i = len(chosen)
        run = chosen[i - i % n_conditions :]
        if any(a == b for other in run for a, b in zip(other, sets, strict=True)):
            return False
        shown = [sets[c] for c in orders[i]]
        return not balance_positions or bool(np.all(seen[positions, shown] < per_position))

    def extend() -> bool:
        if len(chosen) == len(orders):
            return True
        for sets in candidates:
            if fits(sets):
                shown = [sets[c] for c in orders[len(chosen)]]
                chosen.append(sets)
                seen[positions, shown] += 1
                if extend():
                    return True
                chosen.pop()
                seen[positions, shown] -= 1
        return False

    return tuple(chosen) if extend() else None


def set_assignment(number: int, n_conditions: int) -> tuple[int, ...]:
    """Scenario set number (from 1) of each condition index, for participant ``number``."""
    sets = set_square(n_conditions)[order_index(number, n_conditions)]
    return tuple(s + 1 for s in sets)


def trial_rng(study_seed: int, number: int) -> np.random.Generator:
    """The generator that shuffles participant ``number``'s trials:
    ``SeedSequence([study_seed, number])``."""
    whole = isinstance(study_seed, int | np.integer) and not isinstance(study_seed, bool)
    if not whole or study_seed < 0:
        raise DesignError(f"the study seed must be a whole number >= 0, got {study_seed!r}")
    p = _check_positive_int(number, "participant number")
    return np.random.default_rng(np.random.SeedSequence([int(study_seed), p]))


def participant_plan(
    number: int,
    scenario_set: ScenarioSet,
    study_seed: int,
    *,
    conditions: tuple[str, ...] | None = None,
) -> ParticipantPlan:
    """Participant ``number``'s session: training ids, then (position, condition, set, ids)
    per block."""
    names = conditions or _protocol_conditions()
    sets = scenario_set.sets
    if len(sets) != len(names):
        raise DesignError(
            f"the scenario file has {len(sets)} sets but the protocol {len(names)} conditions; "
            "generate one set per condition"
        )
    rng = trial_rng(study_seed, number)
    index = order_index(number, len(names))
    assignment = set_assignment(number, len(names))
    blocks = []
    for position, condition in enumerate(block_orders(len(names))[index], start=1):
        set_number = assignment[condition]
        ids = sorted(sets[set_number - 1])
        shuffled = tuple(ids[i] for i in rng.permutation(len(ids)))
        blocks.append(BlockPlan(position, names[condition], set_number, shuffled))
    return ParticipantPlan(
        number=int(number),
        study_seed=int(study_seed),
        order_index=index,
        training=tuple(s.id for s in scenario_set.training),
        blocks=tuple(blocks),
    )


def orders_rows(
    participants: int,
    scenario_set: ScenarioSet,
    study_seed: int,
    *,
    conditions: tuple[str, ...] | None = None,
) -> list[dict[str, object]]:
    """One row per participant and block: the content of ``orders.csv``."""
    count = _check_positive_int(participants, "the number of participants")
    rows: list[dict[str, object]] = []
    for p in range(1, count + 1):
        plan = participant_plan(p, scenario_set, study_seed, conditions=conditions)
        for block in plan.blocks:
            row: dict[str, object] = {
                "participant": p,
                "order_index": plan.order_index,
                "study_seed": plan.study_seed,
                "block_position": block.position,
                "condition": block.condition,
                "scenario_set": block.scenario_set,
                "training": " ".join(plan.training),
            }
            row.update({f"trial_{i:02d}": sid for i, sid in enumerate(block.scenario_ids, 1)})
            rows.append(row)
    return rows
