"""Time and expansion budgets shared by the searches, checked cheaply inside their loops."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from planner.errors import PlannerError


@dataclass
class Budget:
    """A deadline (seconds from creation) and an optional cap on expansions.

    `time_limit=None` / `max_expansions=None` mean unbounded. The clock is read at most every
    `CHECK_EVERY` calls of `out_of_time`, because a syscall per expansion would dominate the
    tiny tasks the searches mostly see.
    """

    time_limit: float | None = None
    max_expansions: int | None = None
    started: float = field(default_factory=time.perf_counter)
    _calls: int = 0

    CHECK_EVERY = 32

    def __post_init__(self) -> None:
        if self.time_limit is not None and self.time_limit < 0:
            raise PlannerError(f"time limit must be non-negative, got {self.time_limit}")
        if self.max_expansions is not None and self.max_expansions < 0:
            raise PlannerError(f"expansion limit must be non-negative, got {self.max_expansions}")

    @property
    def deadline(self) -> float | None:
        return None if self.time_limit is None else self.started + self.time_limit

    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def out_of_time(self) -> bool:
        if self.time_limit is None:
            return False
        self._calls += 1
        if self._calls % self.CHECK_EVERY != 1:  # the first call checks: a zero limit stops at once
            return False
        return time.perf_counter() >= self.started + self.time_limit

    def out_of_expansions(self, expanded: int) -> bool:
        return self.max_expansions is not None and expanded >= self.max_expansions
