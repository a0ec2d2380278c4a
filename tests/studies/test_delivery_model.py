"""The delivery study's models: people expect cups and devices in separate trips, the robot stacks."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.grounding import ground_pair
from planner.search import all_optimal_plans, optimal_plan
from planner.study import Study, load_study
from planner.validate import validate

DELIVERY = Path(__file__).resolve().parents[2] / "studies" / "delivery"


@pytest.fixture(scope="module")
def delivery() -> Study:
    return load_study(DELIVERY)


def _kinds(study: Study, name: str) -> dict[str, str]:
    return {o.name: o.type for o in study.problem(name).problem.objects}


def _trips(plan: tuple[str, ...]) -> int:
    return sum(1 for s in plan if s.startswith("move "))


@pytest.mark.parametrize("name", ["device-cup-1", "device-cup-4", "device-cup-5", "device-cup-7", "device-cup-8"])
def test_people_expect_separate_trips_for_a_cup_and_a_device(delivery: Study, name: str) -> None:
    kinds = _kinds(delivery, name)
    robot_task, human_task = ground_pair(delivery.robot, delivery.human, delivery.problem(name).problem)
    robot = optimal_plan(robot_task)
    expected = all_optimal_plans(human_task)
    assert robot.plan is not None and expected.complete and expected.plans
    robot_stacks = [s.split()[1:3] for s in robot.plan if s.startswith("stack ")]
    assert any({kinds[a], kinds[b]} == {"cup", "device"} for a, b in robot_stacks)  # one trip, stacked
    for plan in expected.plans:
        assert not any(s.startswith("stack ") for s in plan)
        assert _trips(plan) > _trips(robot.plan)
        assert validate(robot_task, plan).cost > robot.cost


def test_a_cup_may_ride_on_a_parcel(delivery: Study) -> None:
    """Parcels are sturdy: people expect one trip, but with the cup on top, not under the parcel."""
    kinds = _kinds(delivery, "parcel-cup-1")
    robot_task, human_task = ground_pair(delivery.robot, delivery.human, delivery.problem("parcel-cup-1").problem)
    robot = optimal_plan(robot_task)
    expected = all_optimal_plans(human_task)
    assert robot.plan is not None and expected.cost == robot.cost
    for plan in expected.plans:
        stacks = [s.split()[1:3] for s in plan if s.startswith("stack ")]
        assert [(kinds[a], kinds[b]) for a, b in stacks] == [("cup", "parcel")]
    assert tuple(robot.plan) not in set(expected.plans)


def test_stacking_costs_the_fragility_of_the_item_underneath_only_for_people(delivery: Study) -> None:
    robot_stack = delivery.robot.action("stack")
    human_stack = delivery.human.action("stack")
    assert robot_stack is not None and human_stack is not None
    assert robot_stack.cost == 1 and str(human_stack.cost) == "(fragility ?under)"
    assert {a.name for a in delivery.robot.actions} == {a.name for a in delivery.human.actions}
    for p in delivery.problems:
        values = {f.term.args[0]: f.value for f in p.problem.numeric_init if f.term.name == "fragility"}
        kinds = _kinds(delivery, p.name)
        assert {kinds[i] for i, v in values.items() if v > 1} <= {"cup", "device"}
        assert all(values[i] == 1 for i, k in kinds.items() if k == "parcel")
