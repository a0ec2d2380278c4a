"""The compiled uniform-cost search (`planner.search.blind_kernel`) against its readable
reference (`uniform_cost_reference`): the same result, expansion count and node count on tasks
with zero-cost actions and cycles, negative and static preconditions, several words per state,
unsolvable tasks, and under each budget."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from search_tasks import TINY, chains, clique, tiny_task, toggles
from test_search import ipc_task

from planner.search import SearchBudget, optimal_plan
from planner.search.astar import uniform_cost_reference
from planner.search.blind_kernel import uniform_cost
from planner.search.budget import resident_mb
from planner.search.successors import SuccessorGenerator
from planner.task import Task

SOURCES = [*TINY, "gripper/prob01", "blocks/probBLOCKS-4-0", "transport-opt08-strips/p01",
           "parcprinter-opt11-strips/p01", "chains", "clique", "toggles"]


def source_task(name: str) -> Task:
    """The task a name of SOURCES (or of TINY or the IPC list) stands for."""
    made = {"chains": lambda: chains(2, 40),  # 82 fluent atoms: two words per state
            "clique": lambda: clique(6), "toggles": lambda: toggles(6)}  # zero-cost cycles
    if name in made:
        return made[name]()
    return tiny_task(name) if name in TINY else ipc_task(name)


def _both(task: Task, **limits) -> tuple[tuple, tuple]:
    gen = SuccessorGenerator(task)
    found = []
    for run in (uniform_cost, uniform_cost_reference):
        budget = SearchBudget(**limits)
        r = run(task, budget, gen)
        found.append((r.status, r.plan, r.cost, r.expanded, r.stopped_by, budget.nodes))
    return found[0], found[1]


@pytest.mark.parametrize("source", SOURCES)
def test_the_compiled_search_is_the_reference_search(source: str) -> None:
    task = source_task(source)
    compiled, reference = _both(task)
    assert compiled == reference
    assert compiled[0] == ("unsolvable" if source == "locked" else "solved")


@pytest.mark.parametrize("source", ["corridor", "parcprinter-opt11-strips/p01", "clique"])
def test_expansion_and_node_budgets_stop_it_where_they_stop_the_reference(source: str) -> None:
    task = source_task(source)
    for k in (0, 1, 2, 7):
        compiled, reference = _both(task, max_expansions=k)
        assert compiled == reference
        compiled, reference = _both(task, max_nodes=k)
        assert compiled == reference
    assert _both(task, max_nodes=2)[0][4] == "max_nodes"
    assert _both(task, max_expansions=2)[0][4] == "max_expansions"


def test_a_passed_deadline_stops_it_before_the_first_expansion() -> None:
    r = optimal_plan(chains(2, 40), heuristic="blind", time_limit=0.0)
    assert (r.status, r.stopped_by, r.plan, r.expanded) == ("timeout", "time_limit", None, 0)


# Run in a fresh process: resident memory is what the budget measures, and in a long test run
# the memory earlier tests freed is reused first, so a search of a few MiB may not grow it at all.
_MEMORY_BUDGET = """
import json, sys
sys.path.insert(0, sys.argv[1])
from search_tasks import toggles
from planner.search import SearchBudget
from planner.search.blind_kernel import uniform_cost
from planner.search.packed import packed_task
from planner.search.successors import SuccessorGenerator
task = toggles(16)
gen = SuccessorGenerator(task)
packed_task(task, gen)
uniform_cost(task, SearchBudget(max_expansions=1, max_memory_mb=1000), gen)
r = uniform_cost(task, SearchBudget(max_memory_mb=1), gen)
print(json.dumps([r.status, r.stopped_by, r.plan, r.expanded]))
"""


@pytest.mark.skipif(resident_mb() is None, reason="resident memory is read from /proc/self/statm")
def test_a_memory_budget_stops_it() -> None:
    """2^16 states at g = 0: the kernel's state rows, table and open list grow by megabytes. (The
    kernel, its first memory reading included, is loaded and the arrays it reads are built first:
    they count against the budget too.)"""
    out = subprocess.run([sys.executable, "-c", _MEMORY_BUDGET, str(Path(__file__).parent)], capture_output=True,
                         text=True, timeout=120, check=True).stdout
    status, stopped_by, plan, expanded = json.loads(out)
    assert (status, stopped_by, plan) == ("limit", "max_memory_mb", None)
    assert 0 < expanded < 2 ** 16
