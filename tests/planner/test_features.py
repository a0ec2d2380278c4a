"""LABELS.csv -> scores -> FEATURES.csv, and the simulated participants.

The study here is a duck-typed stand-in with the attributes of `planner.study.Study` that
features use, over the "lane" domain of tests/pddl_fixtures.py (M_R with its single wait; the
hand-computed values of test_distances repeated below);
the shipped studies are exercised in test_features_studies.py.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest
from pddl_fixtures import LANE_HUMAN as HUMAN
from pddl_fixtures import LANE_PROBLEM, LANE_WAIT_PROBLEM
from pddl_fixtures import LANE_ROBOT_ONE_WAIT as ROBOT

from planner.distances import NoExpectedPlanError
from planner.distances import features as distance_features
from planner.features import (
    FEATURES_COLUMNS,
    CSVError,
    build_features,
    parse_features,
    parse_labels,
    plan_features,
    plan_scores,
    read_features,
    write_features,
    write_labels,
)
from planner.grounding import ground_pair
from planner.learning import FEATURES_VERSION, human_model_hash
from planner.mapping import parse_mapping
from planner.pddl import parse_domain, parse_problem
from planner.search import all_optimal_plans
from planner.synthetic import judge_optimal, judge_steps, simulate_labels

PROBLEMS = {"lane-1": LANE_PROBLEM, "lane-2": LANE_WAIT_PROBLEM}
PLANS = {
    "lane-1.late": ("lane-1", ("move c0 c1", "move c1 c2", "lighton")),
    "lane-1.early": ("lane-1", ("lighton", "move c0 c1", "move c1 c2")),
    "lane-2.wait": ("lane-2", ("move c0 c1", "wait1 c1", "lighton")),
}


def make_study(human_text: str = HUMAN) -> SimpleNamespace:
    robot = parse_domain(ROBOT, "robot.pddl")
    problems = tuple(SimpleNamespace(name=n, split="train", problem=parse_problem(t, f"{n}.pddl", robot))
                     for n, t in PROBLEMS.items())
    plans = tuple(SimpleNamespace(id=i, problem=p, steps=s, path=Path(f"plans/{i}.plan"))
                  for i, (p, s) in PLANS.items())
    return SimpleNamespace(robot=robot, human=parse_domain(human_text, "human.pddl"), human_text=human_text,
                           mapping=parse_mapping('[actions]\nwait = "wait1"\n', "mapping.toml"),
                           problems=problems, plans=plans)


STUDY = make_study()


def labels_text(rows):
    return "problem,plan_id,participant,step,action,label\n" + "".join(
        f"{p},{i},{who},{k},{a},{lab}\n" for p, i, who, k, a, lab in rows)


def full_labels(plan_id, participant, labels):
    problem, steps = PLANS[plan_id]
    return [(problem, plan_id, participant, k, steps[k - 1], lab) for k, lab in enumerate(labels, 1)]


GOOD = (full_labels("lane-1.late", "alice", [1, 0, 0]) + full_labels("lane-1.late", "bob", [1, 1, 0])
        + full_labels("lane-1.early", "alice", [1, 1, 1]) + full_labels("lane-2.wait", "bob", [0, 1, 1]))


def test_scores_are_fractions_per_plan_and_participant():
    scores = plan_scores(parse_labels(labels_text(GOOD)), STUDY.plans)
    assert scores == {("lane-1.late", "alice"): (1 / 3, 3), ("lane-1.late", "bob"): (2 / 3, 3),
                      ("lane-1.early", "alice"): (1.0, 3), ("lane-2.wait", "bob"): (2 / 3, 3)}


@pytest.mark.parametrize("rows, message", [
    ([("lane-1", "nope", "a", 1, "lighton", 1)], r"L.csv:2: plan 'nope' is not one of the study's plans"),
    ([("lane-2", "lane-1.late", "a", 1, "move c0 c1", 1)], r"L.csv:2: .*belongs to problem 'lane-1'"),
    ([("lane-1", "lane-1.late", "a", 4, "lighton", 1)], r"L.csv:2: .*has 3 step\(s\), no step 4"),
    ([("lane-1", "lane-1.late", "a", 1, "lighton", 1)], r"L.csv:2: step 1 of plan 'lane-1.late' is 'move c0 c1'"),
    (full_labels("lane-1.late", "a", [1, 1, 1]) + [("lane-1", "lane-1.late", "a", 2, "move c1 c2", 0)],
     r"L.csv:5: participant 'a' labels step 2 of 'lane-1.late' twice \(also line 3\)"),
    (full_labels("lane-1.late", "a", [1, 1, 1])[:2], r"L.csv: participant 'a' labelled 2 of the 3 steps .*missing step\(s\) 3"),
])
def test_labels_are_checked_against_the_study(rows, message):
    with pytest.raises(CSVError, match=message):
        plan_scores(parse_labels(labels_text(rows), "L.csv"), STUDY.plans, "L.csv")


@pytest.mark.parametrize("text, message", [
    ("", r"L.csv:1: empty file"),
    ("problem,plan_id,participant,step,action\n", r"L.csv:1: missing column\(s\) label"),
    ("problem,plan_id,participant,step,action,label\nlane-1,x,a,one,lighton,1\n", r"L.csv:2: step must be"),
    ("problem,plan_id,participant,step,action,label\nlane-1,x,a,0,lighton,1\n", r"L.csv:2: step counts from 1"),
    ("problem,plan_id,participant,step,action,label\nlane-1,x,a,1,lighton,yes\n", r"L.csv:2: label must be"),
    ("problem,plan_id,participant,step,action,label\nlane-1,x,,1,lighton,1\n", r"L.csv:2: empty participant"),
])
def test_malformed_labels_name_the_line(text, message):
    with pytest.raises(CSVError, match=message):
        parse_labels(text, "L.csv")


def test_labels_accept_extra_columns_case_and_ipc_action_spelling():
    text = ("Problem,Plan_ID,participant,step,action,label,seconds\n"
            "lane-1,lane-1.late,a,1,(Move C0 C1),1,3.5\n")
    (row,) = parse_labels(text)
    assert (row.problem, row.action, row.label) == ("lane-1", "move c0 c1", 1)


def test_features_are_distances_to_the_distance_minimizing_expected_plan():
    rows = build_features(STUDY, parse_labels(labels_text(GOOD)))
    assert [(r.plan_id, r.participant) for r in rows] == [
        ("lane-1.early", "alice"), ("lane-1.late", "alice"), ("lane-1.late", "bob"), ("lane-2.wait", "bob")]
    by = {(r.plan_id, r.participant): r for r in rows}
    late = by[("lane-1.late", "alice")]
    # Hand-computed in test_distances: E(P_H) of lane-1 is the single plan (lighton, m01, m12);
    # light last vs light first: dA 0, dC 1 - 6/8, dS 2/3.
    assert (late.action, late.causal_link, late.state_sequence) == pytest.approx((0, 1 / 4, 2 / 3))
    assert late.expected_plan == ("lighton", "move c0 c1", "move c1 c2")
    assert (late.expected_plans, late.expected_index, late.expected_complete) == (1, 0, True)
    # The robot's light-first plan: M_R's move needs no light, so its 6 links miss the human's
    # two (lighton,(light),move) links: dC = 1 - 6/8; same actions and states: dA = dS = 0.
    early = by[("lane-1.early", "alice")]
    assert (early.action, early.causal_link, early.state_sequence) == pytest.approx((0, 1 / 4, 0))
    assert early.score == 1.0 and late.score == pytest.approx(1 / 3) and late.labels == 3
    assert {r.human_model_hash for r in rows} == {human_model_hash(HUMAN)}
    assert {r.features_version for r in rows} == {FEATURES_VERSION}
    # Agreement with planner.distances.features over an independently enumerated E(P_H).
    robot_task, human_task = ground_pair(STUDY.robot, STUDY.human, STUDY.problems[1].problem)
    expected = all_optimal_plans(human_task).plans
    f = distance_features(robot_task, human_task, PLANS["lane-2.wait"][1], expected, STUDY.mapping)
    wait = by[("lane-2.wait", "bob")]
    assert (wait.action, wait.causal_link, wait.state_sequence) == f.distances.vector()
    assert wait.expected_plan == f.expected_plan


def test_another_m_h_changes_the_features_and_the_recorded_hash():
    # An M_H identical to M_R (but for the name of wait) expects the robot's plans exactly.
    same = ROBOT.replace("lane-r", "lane-h2").replace("wait1", "wait")
    rows = build_features(STUDY, parse_labels(labels_text(GOOD)), human=parse_domain(same, "h2.pddl"),
                          human_text=same)
    early = next(r for r in rows if r.plan_id == "lane-1.early")
    assert (early.action, early.causal_link, early.state_sequence) == (0, 0, 0)
    assert {r.human_model_hash for r in rows} == {human_model_hash(same)}
    with pytest.raises(ValueError, match="both"):
        build_features(STUDY, [], human=parse_domain(same, "h2.pddl"))


def test_unsolvable_m_h_is_a_clear_error():
    stuck = HUMAN.replace("(:action lighton :parameters () :precondition (and (not (light)))",
                          "(:action lighton :parameters () :precondition (and (light))")
    with pytest.raises(NoExpectedPlanError, match="lane-1.*no plan"):
        plan_features(make_study(stuck))


def test_labels_of_a_problem_m_h_cannot_solve_can_be_left_out():
    """Retraining skips a problem the approved M_H is proved unable to solve (e.g. an answer that
    forbids what the problem needs): its labels have no expected plan to be measured against."""
    no_wait = HUMAN.replace("(:action wait :parameters (?c - cell) :precondition (and (at ?c))",
                            "(:action wait :parameters (?c - cell) :precondition (and (at ?c) (not (at ?c)))")
    assert no_wait != HUMAN
    labels = parse_labels(labels_text(GOOD))
    human = parse_domain(no_wait, "no-wait.pddl")
    with pytest.raises(NoExpectedPlanError, match="lane-2.*no plan \\(proved unsolvable"):
        build_features(STUDY, labels, human=human, human_text=no_wait)
    rows = build_features(STUDY, labels, human=human, human_text=no_wait, unsolvable="skip")
    assert {r.problem for r in rows} == {"lane-1"} and len(rows) == 3


def test_features_csv_round_trip_is_exact(tmp_path):
    rows = build_features(STUDY, parse_labels(labels_text(GOOD)))
    path = tmp_path / "FEATURES.csv"
    text = write_features(rows, path)
    assert text.splitlines()[0] == ",".join(FEATURES_COLUMNS)
    table = read_features(path)
    assert table.X == tuple((r.action, r.causal_link, r.state_sequence) for r in rows)
    assert table.y == tuple(r.score for r in rows)
    assert table.groups == tuple(r.problem for r in rows)
    assert table.human_model_hash == human_model_hash(HUMAN)
    assert table.features_version == FEATURES_VERSION


def test_minimal_features_csv_names_no_m_h():
    table = parse_features("problem,action,causal_link,state_sequence,score\np1,0,0.5,0.25,1\np2,1,1,1,0\n")
    assert table.human_model_hash is None and table.features_version == FEATURES_VERSION
    assert table.X == ((0.0, 0.5, 0.25), (1.0, 1.0, 1.0)) and table.groups == ("p1", "p2")


@pytest.mark.parametrize("text, message", [
    ("problem,action,causal_link,score\n", r"F.csv:1: missing column\(s\) state_sequence"),
    ("problem,action,causal_link,state_sequence,score\np,0,x,0,1\n", r"F.csv:2: causal_link must be a number"),
    ("problem,action,causal_link,state_sequence,score\np,0,nan,0,1\n", r"F.csv:2: causal_link must be finite"),
    ("problem,action,causal_link,state_sequence,score\n", r"F.csv:1: no rows"),
    ("problem,action,causal_link,state_sequence,score,human_model_hash\np,0,0,0,1,aa\np,0,0,0,1,bb\n",
     r"F.csv:3: rows computed against different M_H"),
])
def test_malformed_features_name_the_line(text, message):
    with pytest.raises(CSVError, match=message):
        parse_features(text, "F.csv")


# ------------------------------------------------------------------------------ simulated participants

def test_judgements_follow_the_expected_plan_and_m_h_applicability():
    robot_task, human_task = ground_pair(STUDY.robot, STUDY.human, STUDY.problems[0].problem)
    expected = ("lighton", "move c0 c1", "move c1 c2")
    # Light last: both moves are in the expected plan, but M_H cannot move without the light.
    assert judge_steps(robot_task, human_task, PLANS["lane-1.late"][1], expected, STUDY.mapping) == [0, 0, 1]
    assert judge_steps(robot_task, human_task, PLANS["lane-1.late"][1], expected, STUDY.mapping,
                       require_applicable=False) == [1, 1, 1]
    assert judge_steps(robot_task, human_task, PLANS["lane-1.early"][1], expected, STUDY.mapping) == [1, 1, 1]


def test_simulated_labels_are_seeded_complete_and_noisy_at_the_asked_rate(tmp_path):
    clean = simulate_labels(STUDY, participants=3, noise=0.0)
    assert len(clean) == 3 * 9 and {r.participant for r in clean} == {"sim-1", "sim-2", "sim-3"}
    late = [r.label for r in clean if r.plan_id == "lane-1.late" and r.participant == "sim-2"]
    assert late == [0, 0, 1]
    # wait1 (mapped to wait) is in the expected plan (lighton, m01, wait c1) but M_H cannot move
    # without light; wait and lighton are fine: [0, 1, 1].
    assert [r.label for r in clean if r.plan_id == "lane-2.wait" and r.participant == "sim-1"] == [0, 1, 1]
    a = simulate_labels(STUDY, participants=40, noise=0.2, seed=5)
    assert a == simulate_labels(STUDY, participants=40, noise=0.2, seed=5)
    assert a != simulate_labels(STUDY, participants=40, noise=0.2, seed=6)
    truth = {(r.plan_id, r.step): r.label for r in clean}
    flipped = sum(r.label != truth[(r.plan_id, r.step)] for r in a) / len(a)
    assert 0.15 < flipped < 0.25
    # What the simulator writes, the features stage reads and accepts.
    path = tmp_path / "LABELS.csv"
    write_labels(a, path)
    rows = build_features(STUDY, parse_labels(path.read_text()))
    assert len(rows) == 40 * 3
    with pytest.raises(ValueError):
        simulate_labels(STUDY, participants=0)
    assert simulate_labels(STUDY, split="test") == []


def test_optimal_criterion_judges_steps_by_the_m_h_cost_to_go():
    robot_task, human_task = ground_pair(STUDY.robot, STUDY.human, STUDY.problems[0].problem)
    mapping = STUDY.mapping
    # h*_H: moving needs the light. Light last: M_H cannot move in the dark (0, 0), then the
    # light is the one optimal step left (h* = 1 = c(lighton) + 0).
    assert judge_optimal(robot_task, human_task, PLANS["lane-1.late"][1], mapping) == [0, 0, 1]
    # Light in the middle: at c1 in the dark h* = 2 = 1 + h*(light, c1) = 1 + 1.
    assert judge_optimal(robot_task, human_task, ("move c0 c1", "lighton", "move c1 c2"), mapping) == [0, 1, 1]
    # A wasted wait: h*(light, c0) = 2 but waiting leaves it 2, so 1 + 2 != 2.
    assert judge_optimal(robot_task, human_task, ("lighton", "wait1 c0", "move c0 c1", "move c1 c2"),
                         mapping) == [1, 0, 1, 1]
    # Where M_H cannot reach the goal at all, nothing is explicable.
    dark = make_study(HUMAN.replace("(:action lighton :parameters () :precondition (and (not (light))) "
                                    ":effect (and (light)))", ""))
    r, h = ground_pair(dark.robot, dark.human, dark.problems[0].problem)
    assert judge_optimal(r, h, PLANS["lane-1.early"][1], dark.mapping) == [0, 0, 0]


def test_simulated_labels_with_the_optimal_criterion():
    a = simulate_labels(STUDY, participants=2, noise=0.0, criterion="optimal")
    by = {(r.plan_id, r.participant, r.step): r.label for r in a}
    assert [by[("lane-1.late", "sim-1", k)] for k in (1, 2, 3)] == [0, 0, 1]
    assert [by[("lane-1.early", "sim-2", k)] for k in (1, 2, 3)] == [1, 1, 1]
    assert a == simulate_labels(STUDY, participants=2, noise=0.0, criterion="optimal")
    with pytest.raises(ValueError, match="criterion"):
        simulate_labels(STUDY, criterion="psychic")  # type: ignore[arg-type]
