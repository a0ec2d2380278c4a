"""The budgets that bound the optimal searches: time, expansions, nodes and memory.

One `SearchBudget` is made per call of `optimal_plan` / `all_optimal_plans` and checked inside
every loop, heuristic evaluations included (the compiled heuristics read the deadline
themselves and raise `OutOfTime`), so a time limit bounds the whole call.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Literal

from planner.errors import PlannerError

#: What ended a search early: the names of the library arguments that set the budget.
StoppedBy = Literal["time_limit", "max_expansions", "max_nodes", "max_memory_mb"]

_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


class OutOfTime(Exception):
    """Raised inside a search (by a heuristic evaluation) when the deadline has passed; the
    search catches it and returns status "timeout"."""


def check_deadline(deadline: float | None) -> None:
    """Raise `OutOfTime` when `deadline` (a `time.perf_counter()` reading) has passed: for the
    set-up loops (successor buckets, the relaxed task) that run before any search loop does."""
    if deadline is not None and time.perf_counter() >= deadline:
        raise OutOfTime


def resident_mb() -> float | None:
    """This process's resident memory in MiB (Linux `/proc/self/statm`); None where unknown."""
    try:
        with open("/proc/self/statm", encoding="ascii") as f:
            return int(f.read().split()[1]) * _PAGE / 2**20
    except (OSError, ValueError, IndexError):
        return None


@dataclass(kw_only=True)
class SearchBudget:
    """Limits of one search; None means unbounded.

    - `time_limit`: seconds from `started` (a `time.perf_counter()` reading);
    - `max_expansions`: states expanded by A*;
    - `max_nodes`: all the search nodes of `all_optimal_plans` (A* expansions, states of the
      optimal region, and steps of the plan enumeration, which is where zero-cost cycles make
      dead branches);
    - `max_memory_mb`: growth of the process's resident memory since `started`, read every
      `MEMORY_EVERY` nodes (it covers everything the search keeps: states, edges, plans).

    The clock is read on every `out_of_time` call: about 50 ns, far below the cost of one
    expansion, and never more than one expansion or evaluation late.
    """

    time_limit: float | None = None
    max_expansions: int | None = None
    max_nodes: int | None = None
    max_memory_mb: float | None = None
    started: float = field(default_factory=time.perf_counter)
    nodes: int = 0
    _baseline_mb: float | None = None
    _next_memory_check: int = 0

    MEMORY_EVERY = 4096

    def __post_init__(self) -> None:
        for name in ("time_limit", "max_expansions", "max_nodes", "max_memory_mb"):
            value = getattr(self, name)
            if value is not None and value < 0:
                raise PlannerError(f"{name} must be non-negative, got {value}")
        if self.max_memory_mb is not None:
            self._baseline_mb = resident_mb()

    @property
    def deadline(self) -> float | None:
        """The `time.perf_counter()` reading at which time runs out."""
        return None if self.time_limit is None else self.started + self.time_limit

    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def out_of_time(self) -> bool:
        return self.time_limit is not None and time.perf_counter() >= self.started + self.time_limit

    def out_of_expansions(self, expanded: int) -> bool:
        return self.max_expansions is not None and expanded >= self.max_expansions

    def kernel_limits(self) -> tuple[float, int, int, int, float, float, int, int]:
        """This budget as plain numbers, for a compiled search that counts its nodes itself as
        `count_node` does (`planner.search.blind_kernel`): the deadline (inf: none),
        max_expansions and max_nodes (-1: none), the nodes counted so far, the memory budget in
        MiB (-1: none or unreadable), the baseline, the node count of the next memory reading,
        and `MEMORY_EVERY`."""
        memory = -1.0 if self.max_memory_mb is None or self._baseline_mb is None else float(self.max_memory_mb)
        return (math.inf if self.deadline is None else self.deadline,
                -1 if self.max_expansions is None else self.max_expansions,
                -1 if self.max_nodes is None else self.max_nodes, self.nodes, memory,
                self._baseline_mb or 0.0, self._next_memory_check, self.MEMORY_EVERY)

    def counted(self, nodes: int, next_memory_check: int) -> None:
        """Take back what a compiled search counted (see `kernel_limits`)."""
        self.nodes = int(nodes)
        self._next_memory_check = int(next_memory_check)

    def count_node(self) -> StoppedBy | None:
        """Count one search node; the node or memory budget it exhausts, if any (time is
        checked apart, by `out_of_time`, because evaluations cost time without being nodes)."""
        self.nodes += 1
        if self.max_nodes is not None and self.nodes > self.max_nodes:
            return "max_nodes"
        if self.max_memory_mb is not None and self.nodes >= self._next_memory_check:
            self._next_memory_check = self.nodes + self.MEMORY_EVERY
            now = resident_mb()
            if now is not None and self._baseline_mb is not None and now - self._baseline_mb > self.max_memory_mb:
                return "max_memory_mb"
        return None
