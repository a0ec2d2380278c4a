"""All cost-optimal loopless plans: equal to exhaustive enumeration and to two independent
top-quality planners (SymK, K*), in lexicographic order, with an honest `complete` flag."""

from __future__ import annotations

import pytest
from ipc_benchmarks import ipc_instance
from planning_oracles import kstar_all_optimal, symk_all_optimal
from search_tasks import CORRIDOR_PLANS, loopless_plans, tiny_task, write_tiny

from planner.errors import PlannerError
from planner.grounding import ground
from planner.pddl import load_domain, load_problem
from planner.search import all_optimal_plans, optimal_plan
from planner.validate import validate

# IPC instances where the top-quality planners finish within seconds; K* runs out of time on
# elevators p01 (over 20 s), SymK takes 2 s there. (instance, compare with K* too)
IPC_SMALL = [("gripper/prob01", True), ("blocks/probBLOCKS-4-0", True), ("blocks/probBLOCKS-6-0", True),
             ("transport-opt08-strips/p01", True), ("transport-opt08-strips/p02", True),
             ("parcprinter-opt11-strips/p01", True), ("elevators-opt08-strips/p01", False)]


def _check_plan_set(task, plans, cost) -> None:
    assert list(plans) == sorted(plans), "plans must come in lexicographic order"
    assert len(set(plans)) == len(plans)
    for plan in plans:
        v = validate(task, plan)
        assert v.valid and v.cost == cost
        assert len(set(v.states)) == len(v.states), f"plan revisits a state: {plan}"


@pytest.mark.parametrize("name", ["switches", "corridor", "ring"])
def test_equals_exhaustive_enumeration_of_loopless_plans(name: str) -> None:
    task = tiny_task(name)
    found = all_optimal_plans(task)
    assert found.complete and found.status == "solved"
    assert found.cost == optimal_plan(task).cost
    assert set(found.plans) == set(loopless_plans(task, found.cost))
    _check_plan_set(task, found.plans, found.cost)


def test_hand_counted_sets() -> None:
    assert len(all_optimal_plans(tiny_task("switches")).plans) == 3 * 2 * 1 * 2 ** 3  # orders x press/push
    assert set(all_optimal_plans(tiny_task("corridor")).plans) == CORRIDOR_PLANS
    ring = all_optimal_plans(tiny_task("ring")).plans
    assert ring[0] == ("rotate p1 p2", "finish p2")  # a plan comes before its zero-cost extensions
    assert ring[1] == ("rotate p1 p2", "finish p2", "rotate p2 p3")
    assert len(ring) == 6


@pytest.mark.parametrize("name", ["switches", "corridor", "ring"])
def test_equals_symk_on_tiny_tasks_with_zero_cost_actions(name: str, tmp_path) -> None:
    """K* is left out here: with zero-cost cycles its top-quality set is infinite."""
    domain, problem = write_tiny(name, tmp_path)
    assert set(all_optimal_plans(tiny_task(name)).plans) == symk_all_optimal(domain, problem)


def test_equals_kstar_on_a_task_without_zero_cost_actions(tmp_path) -> None:
    domain, problem = write_tiny("switches", tmp_path)
    assert set(all_optimal_plans(tiny_task("switches")).plans) == kstar_all_optimal(domain, problem)


@pytest.mark.slow
@pytest.mark.parametrize(("instance_id", "with_kstar"), [pytest.param(*i, id=i[0]) for i in IPC_SMALL])
def test_equals_symk_and_kstar_on_small_ipc_instances(instance_id: str, with_kstar: bool) -> None:
    inst = ipc_instance(instance_id)
    d = load_domain(inst.domain)
    task = ground(d, load_problem(inst.problem, d))
    found = all_optimal_plans(task, limit=100_000)
    assert found.complete and found.cost == inst.cost
    ours = set(found.plans)
    assert ours == symk_all_optimal(inst.domain, inst.problem)
    if with_kstar:
        assert ours == kstar_all_optimal(inst.domain, inst.problem)
    _check_plan_set(task, found.plans, found.cost)


def test_the_cap_cuts_the_set_in_order_and_says_so() -> None:
    task = tiny_task("switches")
    full = all_optimal_plans(task)
    assert len(full.plans) == 48 and full.complete
    cut = all_optimal_plans(task, limit=5)
    assert cut.plans == full.plans[:5] and not cut.complete and cut.cost == 3
    assert all_optimal_plans(task, limit=48).complete
    at_47 = all_optimal_plans(task, limit=47)
    assert not at_47.complete and at_47.plans == full.plans[:47]
    none = all_optimal_plans(task, limit=0)
    assert none.plans == () and not none.complete and none.cost == 3
    with pytest.raises(PlannerError):
        all_optimal_plans(task, limit=-1)


def test_unsolvable_and_out_of_time() -> None:
    dead = all_optimal_plans(tiny_task("locked"))
    assert (dead.cost, dead.plans, dead.complete, dead.status) == (None, (), True, "unsolvable")
    late = all_optimal_plans(tiny_task("switches"), time_limit=0.0)
    assert (late.cost, late.plans, late.complete, late.status) == (None, (), False, "timeout")


def test_every_heuristic_gives_the_same_set() -> None:
    task = tiny_task("ring")
    sets = {h: all_optimal_plans(task, heuristic=h).plans for h in ("lmcut", "hmax", "blind")}
    assert sets["lmcut"] == sets["hmax"] == sets["blind"]

