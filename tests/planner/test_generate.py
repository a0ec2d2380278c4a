"""planner.generate: the cost bound, the warning for a bound below the explicable cost, the
tolerance pick, the curve, and a cancelled search keeping what it streamed."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

import pytest

from planner.generate import GenerateSettings, ScoredPlan, choose, cost_bound, curve, generate_problem

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _plan(name: str, cost: int, score: float) -> ScoredPlan:
    return ScoredPlan((name,), cost, score, 0.0, 0.0, 0.0, ())


def test_the_cheaper_plan_wins_within_the_tolerance_and_the_better_one_beyond_it() -> None:
    cheap, dear = _plan("cheap", 7, 0.900), _plan("dear", 11, 0.905)
    assert choose([dear, cheap], 0.01) is cheap
    assert choose([dear, cheap], 0.001) is dear
    assert choose([_plan("a", 7, 0.5), _plan("b", 7, 0.6)], 0.5).plan == ("b",)  # same cost: higher score
    assert choose([], 0.01) is None


def test_the_default_bound_covers_the_explicable_cost_and_a_hand_bound_below_it_warns() -> None:
    assert cost_bound(7, 11, GenerateSettings(margin=2), "p") == (13, [])
    assert cost_bound(7, None, GenerateSettings(margin=0), "p") == (7, [])
    bound, warnings = cost_bound(7, 12, GenerateSettings(max_cost=11), "p")
    assert bound == 11 and "below the explicable cost 12" in warnings[0]
    with pytest.raises(Exception, match="tolerance"):
        GenerateSettings(tolerance=1.5)


def test_curve_numbers_solutions_in_the_order_found_with_the_best_so_far() -> None:
    points = curve([_plan("a", 1, 0.2), _plan("b", 1, 0.5), _plan("c", 1, 0.4)])
    assert points == ((1, 0.2, 0.2), (2, 0.5, 0.5), (3, 0.4, 0.5))


@pytest.fixture(scope="module")
def delivery():  # type: ignore[no-untyped-def]
    from sklearn.tree import DecisionTreeRegressor

    from planner.features import build_features
    from planner.study import load_study, reference_human
    from planner.synthetic import simulate_labels

    study = load_study(STUDIES / "delivery")
    human, _ = reference_human(study)
    rows = build_features(study, simulate_labels(study, participants=3, seed=1, human=human, criterion="optimal"))
    model = DecisionTreeRegressor(max_depth=4, random_state=0).fit(
        [(r.action, r.causal_link, r.state_sequence) for r in rows], [r.score for r in rows])
    return study, human, model


def test_delivery_the_default_bound_finds_the_expected_plan_that_optimal_plus_four_misses(delivery) -> None:  # type: ignore[no-untyped-def]
    study, human, model = delivery
    problem = next(p for p in study.problems if p.split == "test")
    kwargs = dict(robot_text=study.robot_text, problem_text=problem.text)
    default = generate_problem(problem.name, study.robot, human, study.mapping, problem.problem, model,
                               settings=GenerateSettings(time_limit=20, fast_downward=False), **kwargs)
    assert default.explicable_cost is not None and default.max_cost == default.explicable_cost + 2
    assert default.pick is not None and default.pick.score >= default.optimal.score  # type: ignore[union-attr]
    tight = generate_problem(problem.name, study.robot, human, study.mapping, problem.problem, model,
                             settings=GenerateSettings(max_cost=default.explicable_cost - 1, time_limit=20,
                                                       fast_downward=False), **kwargs)
    assert tight.warnings and "below the explicable cost" in tight.warnings[0]
    assert all(c.cost < default.explicable_cost for c in tight.candidates)


def test_a_cancel_during_the_search_returns_what_was_streamed(delivery) -> None:  # type: ignore[no-untyped-def]
    study, human, model = delivery
    problem = next(p for p in study.problems if p.split == "test")
    seen: list[str] = []

    def progress(_fraction: float, text: str) -> None:
        seen.append(text)
        if text.startswith("score"):  # the first improvement: cancel as a job would
            raise KeyboardInterrupt

    @contextmanager
    def interruptible():  # type: ignore[no-untyped-def]
        yield

    out = generate_problem(problem.name, study.robot, human, study.mapping, problem.problem, model,
                           robot_text=study.robot_text, problem_text=problem.text,
                           settings=GenerateSettings(time_limit=20, fast_downward=False), progress=progress,
                           interruptible=interruptible)
    assert out.status == "cancelled" and out.solutions == 1 and out.pick is not None


@pytest.mark.parametrize(("value", "ok"), [("0.05", True), ("1.5", False), ('"high"', False)])
def test_the_study_setting_tolerance_is_read_and_checked(tmp_path: Path, value: str, ok: bool) -> None:
    import shutil

    from planner.errors import StudyError
    from planner.study import load_study

    folder = shutil.copytree(STUDIES / "delivery", tmp_path / "delivery")
    toml = folder / "study.toml"
    toml.write_text(toml.read_text().replace("[settings]\n", f"[settings]\ntolerance = {value}\n", 1))
    if ok:
        assert load_study(folder).settings.tolerance == 0.05
    else:
        with pytest.raises(StudyError, match="'tolerance' must be a number in"):
            load_study(folder)
