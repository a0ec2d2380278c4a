"""The car study's models behave as the paper describes when planners run on them."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.grounding import ground, ground_pair
from planner.search import all_optimal_plans, optimal_plan
from planner.study import Study, human_model, load_study, reference_human
from planner.validate import validate

CAR = Path(__file__).resolve().parents[2] / "studies" / "car"


@pytest.fixture(scope="module")
def car() -> Study:
    return load_study(CAR)


@pytest.fixture(scope="module")
def human(car: Study):  # type: ignore[no-untyped-def]
    return reference_human(car)[0]


def _expected(car: Study, human, name: str) -> set[tuple[str, ...]]:  # type: ignore[no-untyped-def]
    _, human_task = ground_pair(car.robot, human, car.problem(name).problem)
    result = all_optimal_plans(human_task)
    assert result.complete
    return set(result.plans)


def test_the_papers_inexplicable_lane_change_is_a_robot_plan_people_reject(car: Study, human) -> None:  # type: ignore[no-untyped-def]
    """Section 4.1: LeftSqueeze x3 then LeftLightOn is inexplicable, LeftLightOn then LeftSqueeze
    x3 explicable. Both are valid robot plans; only the second is valid in the human model."""
    problem = car.problem("lane-change-left-1").problem
    squeezes = [f"leftsqueeze{k} ego s1 l2 l1" for k in (1, 2, 3)]
    late = ["slowdown ego l2 s0 s1", *squeezes, "leftlighton ego", "accelerate ego l1 s1 s2",
            "accelerate ego l1 s2 s3", "leftlightoff ego"]
    early = ["leftlighton ego", "slowdown ego l2 s0 s1", *squeezes, "leftlightoff ego",
             "accelerate ego l1 s1 s2", "accelerate ego l1 s2 s3"]
    robot_task, human_task = ground_pair(car.robot, human, problem)
    assert validate(robot_task, late).valid and validate(robot_task, early).valid
    assert not validate(human_task, late).valid
    assert validate(human_task, early).valid
    assert tuple(early) in _expected(car, human, "lane-change-left-1")


def test_a_lane_change_takes_three_squeezes(car: Study) -> None:
    task = ground(car.robot, car.problem("lane-change-right-1").problem)
    plan = optimal_plan(task).plan
    assert plan is not None
    assert [s.split()[0] for s in plan if "squeeze" in s] == ["rightsqueeze1", "rightsqueeze2", "rightsqueeze3"]


def test_the_robot_drifts_across_lanes_while_moving_but_people_expect_it_centred(car: Study, human) -> None:  # type: ignore[no-untyped-def]
    """Question 1: M_R may accelerate while squeezing; the Table-1 M_H may not."""
    robot_task, human_task = ground_pair(car.robot, human, car.problem("lane-change-left-1").problem)
    plan = next(p for p in car.plans if p.id == "lane-change-left-1.drift")
    assert validate(robot_task, plan.steps).valid
    result = validate(human_task, plan.steps)
    assert not result.valid and "(squeezingleft ego)" in " ".join(result.failed_atoms)


def test_four_way_stop_robot_waits_three_times_even_on_its_turn(car: Study, human) -> None:  # type: ignore[no-untyped-def]
    problem = car.problem("four-way-stop-5").problem
    robot_task, _ = ground_pair(car.robot, human, problem)
    robot = optimal_plan(robot_task)
    assert robot.plan is not None
    assert [s.split()[0] for s in robot.plan if s.startswith("wait")] == \
        ["waitatstopsign1", "waitatstopsign2", "waitatstopsign3"]
    expected = _expected(car, human, "four-way-stop-5")
    assert all(not any(s.startswith("wait") for s in plan) for plan in expected)
    # The explicable version exists in M_R, dearer: crossing on its turn costs 5, the waits 3 + 1.
    on_turn = ["accelerate ego south-in s0 s1", "accelerate ego south-in s1 s2", "decelerate ego s2 south-in",
               "atstopsignaccelerateonturn ego s2 south-in x1 north-out t0"]
    check = validate(robot_task, on_turn)
    assert check.valid and check.cost == robot.cost + 1


def test_four_way_stop_people_wait_only_for_cars_with_priority(car: Study, human) -> None:  # type: ignore[no-untyped-def]
    expected = _expected(car, human, "four-way-stop-6")  # one car arrived earlier, one later
    for plan in expected:
        assert sum(1 for s in plan if s.startswith("waitatstopsign ")) == 1
        assert plan.index("leftlighton ego") < next(i for i, s in enumerate(plan) if s.startswith("atstopsignleft"))
    # With three cars ahead, the robot's three waits are exactly what people expect.
    robot_task, _ = ground_pair(car.robot, human, car.problem("four-way-stop-7").problem)
    plan = optimal_plan(robot_task).plan
    mapping = car.mapping.for_human(human)
    assert plan is not None and tuple(mapping.canonical_robot(s) for s in plan) in _expected(car, human, "four-way-stop-7")


def test_people_slow_down_near_pedestrians_and_parked_cars(car: Study, human) -> None:  # type: ignore[no-untyped-def]
    """Question 6: a hazard cell is entered with slowdown in every expected plan."""
    for name, cell in (("lane-change-pedestrian-1", "l2 s1 s2"), ("park-left-1", "l1 s2 s3")):
        for plan in _expected(car, human, name):
            assert f"accelerate ego {cell}" not in plan
    robot_plan = optimal_plan(ground(car.robot, car.problem("lane-change-pedestrian-1").problem)).plan
    assert robot_plan is not None and "accelerate ego l2 s1 s2" in robot_plan


def test_move_over_scenario_must_leave_the_police_lane(car: Study) -> None:
    task = ground(car.robot, car.problem("move-over-4").problem)
    plan = optimal_plan(task).plan
    assert plan is not None and plan[-1].endswith(" l2 s3 s4")
    assert any(s.startswith("leftsqueeze3 ego") and s.endswith("l3 l2") for s in plan)


def test_dropped_question_7_would_forbid_passing_beside_the_police_car(car: Study) -> None:
    always = human_model(car, {"q7": "always"})
    _, task = ground_pair(car.robot, always, car.problem("move-over-3").problem)
    result = all_optimal_plans(task)
    assert result.cost is not None and result.cost > 4  # the middle lane beside the police car is closed
    assert all(any(s.startswith("leftsqueeze3") for s in plan) for plan in result.plans)


def test_the_base_human_model_is_the_robot_model_without_its_dearer_crossings(car: Study) -> None:
    robot = {a.name: a for a in car.robot.actions}
    base = {a.name: a for a in car.human.actions}
    assert set(robot) - set(base) == {"atstopsignaccelerateonturn", "atstopsignleftonturn", "atstopsignrightonturn"}
    assert all(base[n] == robot[n] for n in base)
    assert all(robot[n].cost == 5 for n in set(robot) - set(base))
