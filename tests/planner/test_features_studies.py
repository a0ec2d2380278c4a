"""The learning pipeline on the shipped studies (studies/car, studies/delivery).

Simulated participants (planner/synthetic.py) holding the M_H the paper's published answers imply
label every training plan; features are computed against that M_H; a model is trained on them.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.distances import features as distance_features
from planner.features import build_features, plan_features
from planner.grounding import ground_pair
from planner.learning import human_model_hash, train
from planner.pddl.printer import print_domain
from planner.search import all_optimal_plans
from planner.study import load_study, reference_human
from planner.synthetic import simulate_labels

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def shipped(name: str):
    root = STUDIES / name
    if not (root / "study.toml").exists():
        pytest.skip(f"{root} is not a complete study package yet")
    study = load_study(root)
    if not study.plans:
        pytest.skip(f"{root} ships no candidate plans yet")
    return study


@pytest.mark.parametrize("name", ["car", "delivery"])
def test_features_of_every_training_plan_against_the_reference_m_h(name):
    study = shipped(name)
    human, _ = reference_human(study)
    text = print_domain(human)
    labels = simulate_labels(study, participants=3, seed=0, noise=0.1, human=human)
    train_plans = {p.id for p in study.plans
                   if next(q for q in study.problems if q.name == p.problem).split == "train"}
    assert {r.plan_id for r in labels} == train_plans
    rows = build_features(study, labels, human=human, human_text=text)
    assert len(rows) == 3 * len(train_plans)
    assert {r.human_model_hash for r in rows} == {human_model_hash(text)}
    for r in rows:
        assert 0 <= r.action <= 1 and 0 <= r.causal_link <= 1 and 0 <= r.state_sequence <= 1
        assert 0 <= r.score <= 1 and r.expected_plans >= 1
    # Spot-check one plan a problem against planner.distances.features on an independent E(P_H).
    mapping = study.mapping.for_human(human)
    per_plan = plan_features(study, human=human)
    checked = set()
    for plan in study.plans:
        if plan.problem in checked:
            continue
        checked.add(plan.problem)
        problem = next(q for q in study.problems if q.name == plan.problem)
        robot_task, human_task = ground_pair(study.robot, human, problem.problem)
        f = distance_features(robot_task, human_task, plan.steps, all_optimal_plans(human_task).plans, mapping)
        got = per_plan[plan.id]
        assert (got.action, got.causal_link, got.state_sequence) == f.distances.vector()
        assert got.expected_plan == f.expected_plan


def test_a_model_learns_the_simulated_car_participants():
    study = shipped("car")
    human, _ = reference_human(study)
    rows = build_features(study, simulate_labels(study, participants=4, seed=0, human=human), human=human,
                          human_text=print_domain(human))
    report = train([(r.action, r.causal_link, r.state_sequence) for r in rows], [r.score for r in rows],
                   [r.problem for r in rows], algorithms=("ridge", "decision_tree"))
    # Distances to the expected plan explain a good part of the simulated scores, on held-out
    # problems too (0.63 for Ridge when this test was written).
    assert report.score("ridge").heldout_r2 > 0.4
    assert report.score("ridge").fit_r2 >= report.score("ridge").heldout_r2
