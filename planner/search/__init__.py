"""Cost-optimal search on grounded tasks: one optimal plan (A*), or all of them.

`optimal_plan(task)` is A* with LM-cut (or h^max / blind); `all_optimal_plans(task)` enumerates
every cost-optimal loopless plan, the expected-plan set E(P_H) of READING.md, up to a cap. Both
take their budgets as keyword arguments (time, and expansions / nodes / memory), and their
results name the budget that stopped them (`stopped_by`). The heuristics run compiled
(`planner.search.kernels`), beside readable references in `planner.search.heuristics`.
"""

from planner.search.all_optimal import all_optimal_plans
from planner.search.astar import optimal_plan
from planner.search.budget import SearchBudget, StoppedBy
from planner.search.heuristics import HEURISTICS
from planner.search.results import OptimalPlanSet, SearchResult, Status

__all__ = ["HEURISTICS", "OptimalPlanSet", "SearchBudget", "SearchResult", "Status", "StoppedBy",
           "all_optimal_plans", "optimal_plan"]
