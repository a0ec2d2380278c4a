"""The compiled h^max and LM-cut against their readable Python references: the same value on every
state tried (random walks on IPC and corpus tasks, every state of the tiny and random tasks), and
the same optimal costs, plans and optimal-plan sets when the searches use one or the other."""

from __future__ import annotations

import random

import pytest
from hypothesis import given
from ipc_benchmarks import REPO, ipc_instance
from search_tasks import TINY, reachable_states, tiny_task
from test_search_properties import SETTINGS, tasks

from planner.grounding import ground
from planner.pddl import load_domain, load_problem
from planner.search import all_optimal_plans, optimal_plan
from planner.search.heuristics import HEURISTICS, hmax, hmax_reference, lmcut, lmcut_reference
from planner.search.successors import SuccessorGenerator
from planner.task import Task

CORPUS = REPO.parent / "shared" / "ipc-corpus"


def _ipc(instance_id: str) -> Task:
    inst = ipc_instance(instance_id)
    d = load_domain(inst.domain)
    return ground(d, load_problem(inst.problem, d))


def _corpus(domain: str, problem: str) -> Task:
    if not (CORPUS / domain).is_file():
        pytest.skip(f"corpus pair not found under {CORPUS}")
    d = load_domain(CORPUS / domain)
    return ground(d, load_problem(CORPUS / problem, d))


def random_walk_states(task: Task, steps: int, seed: int = 0) -> list[int]:
    """States along random walks from the initial state (restarting at dead ends)."""
    gen = SuccessorGenerator(task)
    rnd = random.Random(seed)
    states, state = [task.init], task.init
    for _ in range(steps):
        moves = gen.successors(state)
        state = rnd.choice(moves)[1] if moves else task.init
        states.append(state)
    return states


def _assert_same_values(task: Task, states: list[int]) -> None:
    for fast, reference in ((lmcut, lmcut_reference), (hmax, hmax_reference)):
        f, r = fast(task), reference(task)
        assert [f(s) for s in states] == [r(s) for s in states], fast.__name__


@pytest.mark.parametrize("instance_id", ["gripper/prob01", "blocks/probBLOCKS-6-0", "transport-opt08-strips/p02",
                                         "parcprinter-opt11-strips/p01", "elevators-opt08-strips/p01",
                                         "woodworking-opt11-strips/p01"])
def test_same_values_on_random_walks_through_ipc_tasks(instance_id: str) -> None:
    task = _ipc(instance_id)
    _assert_same_values(task, random_walk_states(task, 150))


@pytest.mark.slow
@pytest.mark.parametrize(("domain", "problem"), [
    ("childsnack-sat14-strips/domain.pddl", "childsnack-sat14-strips/child-snack_pfile05.pddl"),
    ("hiking-agl14-strips/domain.pddl", "hiking-agl14-strips/testing-3-4-3.pddl"),
])
def test_same_values_on_large_corpus_tasks(domain: str, problem: str) -> None:
    task = _corpus(domain, problem)
    _assert_same_values(task, random_walk_states(task, 40))


@pytest.mark.parametrize("name", sorted(TINY))
def test_same_values_on_every_state_of_the_tiny_tasks(name: str) -> None:
    task = tiny_task(name)
    _assert_same_values(task, list(reachable_states(task)))


@SETTINGS
@given(tasks())
def test_same_values_on_every_state_of_random_tasks(task: Task) -> None:
    _assert_same_values(task, list(reachable_states(task)))


@pytest.mark.parametrize("source", ["ring", "corridor", "switches", "gripper/prob01", "transport-opt08-strips/p01",
                                    "blocks/probBLOCKS-4-0"])
def test_same_optimal_plan_and_plan_set_with_the_reference(source: str, monkeypatch) -> None:
    task = tiny_task(source) if source in TINY else _ipc(source)
    fast = optimal_plan(task), all_optimal_plans(task, limit=20_000)
    monkeypatch.setitem(HEURISTICS, "lmcut", lmcut_reference)
    slow = optimal_plan(task), all_optimal_plans(task, limit=20_000)
    assert (fast[0].plan, fast[0].cost, fast[0].expanded) == (slow[0].plan, slow[0].cost, slow[0].expanded)
    assert (fast[1].cost, fast[1].plans, fast[1].complete) == (slow[1].cost, slow[1].plans, slow[1].complete)
