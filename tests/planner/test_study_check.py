"""planner/study_check.py: the shipped studies show the paper's effect on their test problems."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.grounding import ground_pair
from planner.mapping import ActionMapping
from planner.study import load_study, reference_human
from planner.study_check import ProblemCheck, check_study, explicable_cost

STUDIES = Path(__file__).resolve().parents[2] / "studies"


@pytest.fixture(scope="module")
def rows() -> dict[str, list[ProblemCheck]]:
    """check_study of each shipped study against its reference M_H, computed once for the module."""
    checks = {}
    for slug in ("car", "delivery"):
        study = load_study(STUDIES / slug)
        human, _ = reference_human(study)
        checks[slug] = check_study(study, human)
    return checks


@pytest.mark.parametrize("slug", ["car", "delivery"])
def test_optimal_robot_plan_is_unexpected_on_at_least_half_the_test_problems(
        slug: str, rows: dict[str, list[ProblemCheck]]) -> None:
    tests = [r for r in rows[slug] if r.split == "test"]
    assert all(r.status == "solved" and r.expected_complete for r in rows[slug])
    unexpected = [r.problem for r in tests if r.optimal_is_expected is False]
    assert len(unexpected) * 2 >= len(tests), unexpected


def test_car_explicable_plans_cost_more_on_several_test_problems_and_the_same_on_others(
        rows: dict[str, list[ProblemCheck]]) -> None:
    """Figure 6 of the paper: 7 of 13 dearer, 6 as cheap."""
    tests = [r for r in rows["car"] if r.split == "test"]
    assert len(tests) == 13
    assert all(r.explicable_cost is not None and r.robot_cost is not None for r in tests)
    dearer = [r.problem for r in tests if r.explicable_cost > r.robot_cost]  # type: ignore[operator]
    same = [r.problem for r in tests if r.explicable_cost == r.robot_cost]
    assert len(dearer) == 7 and len(same) == 6
    # Where the explicable plan is dearer, no optimal robot plan can be expected.
    assert all(r.optimal_is_expected is False for r in tests if r.problem in dearer)


def test_delivery_explicable_plans_are_all_dearer(rows: dict[str, list[ProblemCheck]]) -> None:
    """Figure 8: whenever cups are involved, separate trips make every explicable plan dearer."""
    tests = [r for r in rows["delivery"] if r.split == "test"]
    assert len(tests) == 8
    assert all(r.explicable_cost > r.robot_cost for r in tests)  # type: ignore[operator]


def test_rows_count_the_shipped_plans(rows: dict[str, list[ProblemCheck]]) -> None:
    by_name = {r.problem: r for r in rows["car"]}
    assert by_name["lane-change-left-1"].plans_checked == 4
    assert all(r.plans_checked == 0 for r in rows["car"] if r.split == "test")


def test_explicable_cost_chooses_the_cheapest_robot_version_of_an_expected_step() -> None:
    """The car's four-way stop: an expected plan crossing straight away needs M_R's dearer
    on-turn crossing; with three cars ahead, the robot's own cheap crossing reads the same."""
    study = load_study(STUDIES / "car")
    human, _ = reference_human(study)
    mapping = study.mapping.for_human(human)
    first = study.problem("four-way-stop-5").problem
    robot_task, _ = ground_pair(study.robot, human, first)
    go = ("accelerate ego south-in s0 s1", "accelerate ego south-in s1 s2", "decelerate ego s2 south-in",
          "atstopsignaccelerate ego s2 south-in x1 north-out t0")
    assert explicable_cost(robot_task, mapping, [go]) == 3 + 5
    assert explicable_cost(robot_task, ActionMapping(), [go]) is None  # without the mapping: not executable
    assert explicable_cost(robot_task, mapping, []) is None
