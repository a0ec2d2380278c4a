"""The values the searches return: frozen, so callers can keep and compare them freely."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Status = Literal["solved", "unsolvable", "timeout", "limit"]


@dataclass(frozen=True)
class SearchResult:
    """One optimal search. `plan`/`cost` are set iff `status == "solved"`.

    "unsolvable" is a proof (the whole reachable space, pruned only by an admissible heuristic's
    dead ends, was exhausted); "timeout" and "limit" mean the time or expansion budget ran out.
    `expanded` counts expansions as Fast Downward does (a re-opened state counts again).
    """

    status: Status
    plan: tuple[str, ...] | None
    cost: int | None
    expanded: int
    seconds: float


@dataclass(frozen=True)
class OptimalPlanSet:
    """All cost-optimal loopless plans (the expected-plan set E(P_H)), in lexicographic order of
    their action-name sequences (a plan before its own extensions).

    `cost` is None when no plan was found: `status` says whether that is a proof ("unsolvable")
    or the budget ("timeout"). `complete` is True only when `plans` is the whole set: False when
    `limit` cut it or time ran out during enumeration.
    """

    cost: int | None
    plans: tuple[tuple[str, ...], ...]
    complete: bool
    status: Status = "solved"
    seconds: float = 0.0
