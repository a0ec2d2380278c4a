"""Simulated pilot participants: labels by the rational observer, answers by the true model, noise."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from planner.grounding import ground_pair
from planner.simulated_participants import TrueModel, population
from planner.study import Study, load_study, reference_human
from planner.synthetic import judge_optimal

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def car() -> Study:
    return load_study(REPO / "studies" / "car")


def true_model(car: Study, name: str = "reference") -> TrueModel:
    domain, _ = reference_human(car)
    return TrueModel.of(name, domain, robot=car.robot, base=car.human, mapping=car.mapping,
                        questions=car.questionnaire)


def test_without_noise_labels_are_the_rational_observers_and_answers_the_implied_ones(car: Study) -> None:
    model = true_model(car)
    [who] = population([(model, 1.0)], 1, noise=0.0, seed=3)
    problems = {p.name: p.problem for p in car.problems}
    for plan in car.plans[:6]:
        robot_task, human_task = ground_pair(car.robot, model.domain, problems[plan.problem])
        expected = judge_optimal(robot_task, human_task, plan.steps, car.mapping.for_human(model.domain))
        assert who.labels(problems[plan.problem], plan.steps) == expected
    for q in car.questionnaire:
        values = [o.value for o in q.options]
        implied = model.answers[q.id]
        assert who.answer(q.id, values) == implied if implied else who.answer(q.id, values) in values


def test_full_noise_flips_every_label_and_every_decided_answer(car: Study) -> None:
    model = true_model(car)
    [clean] = population([(model, 1.0)], 1, noise=0.0, seed=1)
    [flipped] = population([(model, 1.0)], 1, noise=1.0, seed=1)
    plan = car.plans[0]
    problem = next(p.problem for p in car.problems if p.name == plan.problem)
    assert flipped.labels(problem, plan.steps) == [1 - v for v in clean.labels(problem, plan.steps)]
    for q in car.questionnaire:
        if model.answers[q.id] is not None:
            assert flipped.answer(q.id, [o.value for o in q.options]) != model.answers[q.id]


def test_shares_and_seeds(car: Study) -> None:
    main, other = true_model(car, "main"), true_model(car, "other")
    people = population([(main, 1.0), (other, 0.2)], 20, noise=0.1, seed=7)
    assert Counter(p.model.name for p in people) == {"main": 16, "other": 4}
    again = population([(main, 1.0), (other, 0.2)], 20, noise=0.1, seed=7)
    assert [p.model.name for p in people] == [p.model.name for p in again]
    assert [p.rng.random() for p in people] == [p.rng.random() for p in again]
    with pytest.raises(ValueError, match="shares"):
        population([(main, 1.0), (other, 1.5)], 5, noise=0.1, seed=0)
    with pytest.raises(ValueError, match="probability"):
        population([(main, 1.0)], 5, noise=2.0, seed=0)


def test_answers_do_not_depend_on_how_many_steps_the_server_dealt_first(car: Study) -> None:
    """The server chooses each participant's plans, so the number of labels drawn before the
    questionnaire differs between runs of a pilot; the answers (and so the human model the pilot
    aggregates) must not."""
    model = true_model(car)
    plan = car.plans[0]
    problem = next(p.problem for p in car.problems if p.name == plan.problem)

    def answers(plans_labelled: int) -> list[str]:
        people = population([(model, 1.0)], 20, noise=0.1, seed=3)
        for who in people:
            for _ in range(plans_labelled):
                who.labels(problem, plan.steps)
        return [who.answer(q.id, [o.value for o in q.options]) for who in people for q in car.questionnaire]

    assert answers(0) == answers(1) == answers(5)
