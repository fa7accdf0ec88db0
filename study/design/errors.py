"""Errors of the study design: scenario generation, counterbalancing and the order ledger.

- :class:`DesignError`: base class; a design input is unusable.
- :class:`GenerationError`: scenario generation cannot meet its constraints.
- :class:`ScenarioFileError`: a scenario file is missing or malformed.
- :class:`LedgerError`: an order-ledger action breaks a rule, or the ledger file is damaged.
"""

from __future__ import annotations

from study.errors import StudyError


class DesignError(StudyError):
    """A study-design input is unusable; the message says which and what to do."""


class GenerationError(DesignError):
    """Scenario generation gave up; the message names the constraints that failed and how often."""


class ScenarioFileError(DesignError):
    """A scenario file is missing, malformed or of another schema version."""


class LedgerError(DesignError):
    """An order-ledger action breaks a rule (e.g. assigning a completed participant)."""
