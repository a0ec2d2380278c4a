"""The values the searches return: frozen, so callers can keep and compare them freely."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from planner.search.budget import StoppedBy

Status = Literal["solved", "unsolvable", "timeout", "limit"]


@dataclass(frozen=True)
class SearchResult:
    """One optimal search. `plan`/`cost` are set iff `status == "solved"`.

    "unsolvable" is a proof (the whole reachable space, pruned only by an admissible heuristic's
    dead ends, was exhausted); "timeout" means the time limit ran out, "limit" another budget;
    `stopped_by` names the budget (the library argument that set it) in both cases.
    `expanded` counts expansions as Fast Downward does (a re-opened state counts again).
    """

    status: Status
    plan: tuple[str, ...] | None
    cost: int | None
    expanded: int
    seconds: float
    stopped_by: StoppedBy | None = None


@dataclass(frozen=True)
class OptimalPlanSet:
    """All cost-optimal loopless plans (the expected-plan set E(P_H)), in lexicographic order of
    their action-name sequences (a plan before its own extensions).

    `cost` is None when no plan was found: `status` says whether that is a proof ("unsolvable")
    or a budget ("timeout" for the time limit, "limit" for the node or memory budget). A budget
    can also stop the enumeration after C* is known: then `cost` is set, `plans` holds what was
    found and `status` is "timeout" / "limit". `stopped_by` names the budget that stopped the
    search ("time_limit", "max_nodes", "max_memory_mb"), None otherwise. `complete` is True only
    when `plans` is the whole set: False when `limit` cut it (status "solved") or a budget did.
    `nodes` counts the search nodes (A* expansions, optimal-region states, enumeration steps).
    """

    cost: int | None
    plans: tuple[tuple[str, ...], ...]
    complete: bool
    status: Status = "solved"
    seconds: float = 0.0
    stopped_by: StoppedBy | None = None
    nodes: int = 0
