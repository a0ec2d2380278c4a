"""The compiled A* with h^max and LM-cut (`planner.search.astar_kernel`) against its readable
reference (`astar_reference`): the same result, plan, expansion count and node count on IPC and
random tasks, tasks with zero-cost cycles, several words per state, unsolvable tasks, dead ends,
and under each budget. `optimal_plan` runs the compiled one; these tests say it is the same
search as the reference, not merely a search that also finds an optimal plan."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given
from search_tasks import TINY, chains
from test_blind_kernel import source_task
from test_search import ipc_task
from test_search_kernels import CORPUS
from test_search_properties import SETTINGS, tasks

from planner.grounding import ground
from planner.pddl import load_domain, load_problem
from planner.search import SearchBudget, optimal_plan
from planner.search.astar import astar, astar_reference
from planner.search.budget import resident_mb
from planner.search.heuristics import HEURISTICS
from planner.search.successors import SuccessorGenerator
from planner.task import Task

SOURCES = [*TINY, "gripper/prob01", "blocks/probBLOCKS-4-0", "transport-opt08-strips/p01",
           "parcprinter-opt11-strips/p01", "elevators-opt08-strips/p02", "chains", "clique", "toggles"]


def _both(task: Task, heuristic: str, **limits) -> tuple[tuple, tuple]:
    """(compiled, reference): status, plan, cost, expansions, what stopped it, nodes counted."""
    gen = SuccessorGenerator(task)
    found = []
    for run in (astar, astar_reference):
        budget = SearchBudget(**limits)
        r = run(task, HEURISTICS[heuristic](task), budget, gen)
        found.append((r.status, r.plan, r.cost, r.expanded, r.stopped_by, budget.nodes))
    return found[0], found[1]


@pytest.mark.parametrize("heuristic", ["hmax", "lmcut"])
@pytest.mark.parametrize("source", SOURCES)
def test_the_compiled_search_is_the_reference_search(source: str, heuristic: str) -> None:
    compiled, reference = _both(source_task(source), heuristic)
    assert compiled == reference
    assert compiled[0] == ("unsolvable" if source == "locked" else "solved")


@SETTINGS
@given(tasks())
def test_the_compiled_search_is_the_reference_search_on_random_tasks(task: Task) -> None:
    for heuristic in ("hmax", "lmcut"):
        compiled, reference = _both(task, heuristic)
        assert compiled == reference


@pytest.mark.parametrize("source", ["gripper/prob01", "elevators-opt08-strips/p02", "toggles"])
def test_expansion_and_node_budgets_stop_it_where_they_stop_the_reference(source: str) -> None:
    task = source_task(source)
    for k in (0, 1, 2, 7):
        for limit in ("max_expansions", "max_nodes"):
            compiled, reference = _both(task, "lmcut", **{limit: k})
            assert compiled == reference
    assert _both(task, "lmcut", max_nodes=2)[0][4] == "max_nodes"
    assert _both(task, "lmcut", max_expansions=2)[0][4] == "max_expansions"


@pytest.mark.parametrize("heuristic", ["hmax", "lmcut"])
def test_a_passed_deadline_stops_it_before_the_first_expansion(heuristic: str) -> None:
    r = optimal_plan(chains(2, 40), heuristic=heuristic, time_limit=0.0)
    assert (r.status, r.stopped_by, r.plan, r.expanded) == ("timeout", "time_limit", None, 0)


def test_the_budgets_time_limit_bounds_evaluations_of_a_heuristic_built_without_one() -> None:
    """bench/planner.py builds its heuristic without a deadline and gives the search a budget. On
    transport-sat11 p01 (21,136 ground actions) an LM-cut evaluation takes about a second and most
    pops re-queue a state instead of expanding it: with the clock read only every thousand pops
    and successors, a 1 s limit ran for 27 s."""
    if not (CORPUS / "transport-sat11-strips" / "domain.pddl").is_file():
        pytest.skip(f"corpus pair not found under {CORPUS}")
    d = load_domain(CORPUS / "transport-sat11-strips" / "domain.pddl")
    task = ground(d, load_problem(CORPUS / "transport-sat11-strips" / "p01.pddl", d))
    h, gen = HEURISTICS["lmcut"](task), SuccessorGenerator(task)
    for _ in range(2):  # the first spends most of its second packing the task; the second searches
        started = time.perf_counter()
        r = astar(task, h, SearchBudget(time_limit=1.0), gen)
        assert (r.status, r.stopped_by) == ("timeout", "time_limit")
        assert time.perf_counter() - started < 2.0


def test_it_is_what_optimal_plan_runs() -> None:
    """The speed-up reaches users only if `optimal_plan` takes this path: a heuristic built by
    HEURISTICS carries what the kernel needs, and a plain callable does not."""
    task = ipc_task("gripper/prob01")
    assert HEURISTICS["lmcut"](task).relaxed.want_lmcut
    assert not HEURISTICS["hmax"](task).relaxed.want_lmcut
    r = optimal_plan(task)
    assert (r.status, r.cost) == ("solved", 11)


_MEMORY_BUDGET = """
import json, sys
sys.path.insert(0, sys.argv[1])
from search_tasks import toggles
from planner.search import SearchBudget
from planner.search.astar import astar
from planner.search.heuristics import hmax
from planner.search.packed import packed_task
from planner.search.successors import SuccessorGenerator
task = toggles(16)
gen = SuccessorGenerator(task)
packed_task(task, gen)
astar(task, hmax(task), SearchBudget(max_expansions=1, max_memory_mb=1000), gen)
r = astar(task, hmax(task), SearchBudget(max_memory_mb=1), gen)
print(json.dumps([r.status, r.stopped_by, r.plan, r.expanded]))
"""


@pytest.mark.skipif(resident_mb() is None, reason="resident memory is read from /proc/self/statm")
def test_a_memory_budget_stops_it() -> None:
    """2^16 states of f = 0 (as in test_blind_kernel, in a fresh process for the same reason)."""
    out = subprocess.run([sys.executable, "-c", _MEMORY_BUDGET, str(Path(__file__).parent)], capture_output=True,
                         text=True, timeout=120, check=True).stdout
    status, stopped_by, plan, expanded = json.loads(out)
    assert (status, stopped_by, plan) == ("limit", "max_memory_mb", None)
    assert 0 < expanded < 2 ** 16
