"""The three plan distances, the composite and the distance-minimizing expected plan.

Every expected value is computed by hand in the test from READING.md's definitions, on a toy
"lane" domain (tests/pddl_fixtures.py) small enough to list every atom, link and state.
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pddl_fixtures import LANE_HUMAN as HUMAN
from pddl_fixtures import LANE_MAPPING_TOML
from pddl_fixtures import LANE_PROBLEM as PROBLEM
from pddl_fixtures import LANE_ROBOT as ROBOT
from pddl_fixtures import LANE_WAIT_PROBLEM as WAIT_PROBLEM

from planner.distances import (
    GOAL,
    INIT,
    LinkMode,
    NoExpectedPlanError,
    Vocabulary,
    action_distance,
    causal_link_distance,
    causal_links,
    distances,
    features,
    jaccard_distance,
    link_key,
    sequence_distance,
    state_distance,
    state_sequence_distance,
    trace,
    unpack_link,
)
from planner.errors import PlanFormatError
from planner.grounding import ground_pair
from planner.mapping import IDENTITY, parse_mapping
from planner.pddl import parse_domain, parse_problem

MAPPING = parse_mapping(LANE_MAPPING_TOML, "mapping.toml")

P = ["move c0 c1", "move c1 c2", "lighton"]            # robot: light last
Q = ["lighton", "move c0 c1", "move c1 c2"]            # human: light first


def tasks(problem: str = PROBLEM):
    robot = parse_domain(ROBOT, "robot.pddl")
    human = parse_domain(HUMAN, "human.pddl")
    return ground_pair(robot, human, parse_problem(problem, "problem.pddl", robot))


def pair(robot_steps, human_steps, problem=PROBLEM, mapping=MAPPING, mode=LinkMode.NGUYEN, vocab=None):
    rt, ht = tasks(problem)
    mask = rt.fluent_mask | ht.fluent_mask
    vocab = vocab or Vocabulary()
    a = trace(rt, robot_steps, mapping.canonical_robot, fluent_mask=mask, links=mode, vocabulary=vocab)
    b = trace(ht, human_steps, mapping.canonical_human, fluent_mask=mask, links=mode, vocabulary=vocab)
    return a, b, mask


def test_atom_numbering_and_fluents_are_what_the_hand_computations_assume():
    rt, ht = tasks()
    assert rt.atoms == ("(at c0)", "(at c1)", "(at c2)", "(light)", "(next c0 c1)", "(next c1 c2)",
                        "(waited)")
    assert rt.atoms is not ht.atoms or rt.atoms == ht.atoms
    # (next ..) is static in both models: states for distances leave it out.
    assert rt.fluent_mask | ht.fluent_mask == 0b1001111


def test_hand_computed_distances_light_last_vs_light_first():
    a, b, mask = pair(P, Q)
    # dA: both plans use {move c0 c1, move c1 c2, lighton}: 1 - 3/3 = 0.
    assert action_distance(a, b) == 0
    # Links of P (M_R): (init,(at c0),m01) (init,(next c0 c1),m01) (m01,(at c1),m12)
    #   (init,(next c1 c2),m12) (m12,(at c2),goal) (lighton,(light),goal)          -> 6
    # Links of Q (M_H, move needs light): the same 6 plus (lighton,(light),m01) and
    #   (lighton,(light),m12); (lighton,(light),goal) is shared                     -> 8
    #   Q's own list: m01: at c0, next01, light; m12: at c1, next12, light; goal: at c2, light = 8
    # Intersection 6, union 8: dC = 1 - 6/8 = 1/4.
    assert a.link_names() == sorted([
        ("<init>", "(at c0)", "move c0 c1"), ("<init>", "(next c0 c1)", "move c0 c1"),
        ("move c0 c1", "(at c1)", "move c1 c2"), ("<init>", "(next c1 c2)", "move c1 c2"),
        ("move c1 c2", "(at c2)", "<goal>"), ("lighton", "(light)", "<goal>")])
    assert len(b.links) == 8
    assert causal_link_distance(a, b) == pytest.approx(1 - 6 / 8)
    # States (fluents only; s_0 not compared):
    #   P: {at c1} {at c2} {at c2, light};  Q: {at c0, light} {at c1, light} {at c2, light}
    #   d = 1 - 0/3, 1 - 0/3, 1 - 2/2 -> dS = (1 + 1 + 0) / 3 = 2/3.
    assert state_sequence_distance(a, b, mask) == pytest.approx(2 / 3)
    d = distances(a, b, mask)
    assert d.composite == pytest.approx(0 + 1 / 4 + 2 / 3)
    assert d.vector() == (d.action, d.causal_link, d.state_sequence)


def test_literal_adjacent_variant_is_an_option_with_its_own_values():
    vocab = Vocabulary()
    a, b, _ = pair(P, Q, mode=LinkMode.ADJACENT, vocab=vocab)
    # P: (m01,(at c1),m12) only; (m12 -> lighton) shares no atom.  Q: (lighton,(light),m01),
    # (m01,(at c1),m12). No init/goal pseudo-steps. dC = 1 - 1/2.
    assert a.link_names() == [("move c0 c1", "(at c1)", "move c1 c2")]
    assert b.link_names() == [("lighton", "(light)", "move c0 c1"), ("move c0 c1", "(at c1)", "move c1 c2")]
    assert causal_link_distance(a, b) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="link modes"):
        distances(a, pair(P, Q, vocab=vocab)[1], 0)


def test_mapping_many_robot_schemas_to_one_human_schema():
    human = ["lighton", "move c0 c1", "wait c1"]
    # Shared links of both plans: (init,(at c0),m01) (init,(next c0 c1),m01) (m01,(at c1),wait)
    # (m01,(at c1),goal) (lighton,(light),goal) (wait,(waited),goal) = 6. M_H's move also
    # consumes the light: +(lighton,(light),m01) on the human side. wait2 (M_R) needs the light:
    # +(lighton,(light),wait) on the robot side.
    #   wait1: 6 vs 7 links, 6 shared -> dC = 1 - 6/7;  wait2: 7 vs 7, 6 shared -> 1 - 6/8.
    for robot_wait, d_c in (("wait1 c1", 1 - 6 / 7), ("wait2 c1", 1 - 6 / 8)):
        a, b, mask = pair(["lighton", "move c0 c1", robot_wait], human, WAIT_PROBLEM)
        assert a.steps[-1] == "wait c1"
        d = distances(a, b, mask)
        # Same canonical actions and the same states: dA = dS = 0.
        assert (d.action, d.state_sequence) == (0, 0)
        assert d.causal_link == pytest.approx(d_c)
    # Without the mapping, wait1 c1 and wait c1 are different actions:
    # dA = 1 - |{lighton, m01}| / |{lighton, m01, wait1 c1, wait c1}| = 1/2.
    a, b, mask = pair(["lighton", "move c0 c1", "wait1 c1"], human, WAIT_PROBLEM, mapping=IDENTITY)
    assert action_distance(a, b) == 0.5
    # The two links naming the wait step no longer match: 6 vs 7 links, 4 shared -> 1 - 4/9.
    assert causal_link_distance(a, b) == pytest.approx(1 - 4 / 9)


def test_state_sequence_distance_of_unequal_lengths():
    # P (3 steps) vs Q[:1] = (lighton) in M_H: n = 3, n' = 1.
    # s_1: {at c1} vs {at c0, light}: d = 1. Then (n - n') = 2: dS = (1 + 2) / 3 = 1.
    a, b, mask = pair(P, Q[:1])
    assert state_sequence_distance(a, b, mask) == 1
    # Q[:2] vs Q: identical first two states, one missing: (0 + 0 + 1) / 3.
    a, b, mask = pair(["lighton", "move c0 c1"], Q)
    assert state_sequence_distance(a, b, mask) == pytest.approx(1 / 3)


def test_two_empty_plans_are_at_distance_zero():
    a, b, mask = pair([], [])
    d = distances(a, b, mask)
    assert (d.action, d.causal_link, d.state_sequence) == (0, 0, 0)
    # An empty plan still has goal links (from init): 2 here, the same on both sides.
    assert len(a.links) == 2


def test_static_atoms_do_not_enter_state_distance():
    # Traced without a mask and compared on every atom, the states share 2 static atoms each.
    rt, ht = tasks()
    vocab = Vocabulary()
    a = trace(rt, P, MAPPING.canonical_robot, vocabulary=vocab)
    b = trace(ht, Q, MAPPING.canonical_human, vocabulary=vocab)
    everything = (1 << len(a.atoms)) - 1
    with_statics = state_sequence_distance(a, b, everything)
    assert state_sequence_distance(a, b, rt.fluent_mask | ht.fluent_mask) == pytest.approx(2 / 3)
    # s_1 with statics: {at c1, n01, n12} vs {at c0, light, n01, n12}: 1 - 2/5.
    assert with_statics == pytest.approx((1 - 2 / 5 + 1 - 2 / 5 + 0) / 3)


def test_distance_minimizing_expected_plan_and_tie_order():
    rt, ht = tasks()
    detour = ["lighton", "move c0 c1", "wait c1", "move c1 c2"]
    f = features(rt, ht, P, [detour, Q], MAPPING, vocabulary=Vocabulary())
    assert f.expected_plan == tuple(Q) and f.expected_index == 1 and f.expected_count == 2
    assert f.distances.composite == pytest.approx(1 / 4 + 2 / 3)
    # A tie keeps the first plan in E(P_H) order.
    g = features(rt, ht, P, [Q, list(Q)], MAPPING)
    assert g.expected_index == 0 and g.expected_count == 2
    with pytest.raises(NoExpectedPlanError):
        features(rt, ht, P, [], MAPPING)


def test_unexecutable_plan_is_a_clear_error():
    rt, _ = tasks()
    with pytest.raises(PlanFormatError, match=r"plan.ipc: .*step 1 \(move c1 c2\).*\(at c1\)"):
        trace(rt, ["move c1 c2"], source="plan.ipc")


def test_traces_from_different_vocabularies_or_numberings_are_refused():
    a, _, mask = pair(P, Q)
    _, b, _ = pair(P, Q)
    with pytest.raises(ValueError, match="vocabularies"):
        distances(a, b, mask)


def test_link_keys_round_trip():
    assert unpack_link(link_key(5, 7, 9)) == (5, 7, 9)
    assert unpack_link(link_key(INIT, 0, GOAL)) == (0, 0, 1)
    assert len({link_key(p, a, c) for p, a, c in itertools.product(range(4), repeat=3)}) == 64


def test_causal_links_as_a_pure_helper_matches_trace():
    rt, _ = tasks()
    vocab = Vocabulary()
    t = trace(rt, P, vocabulary=vocab)
    actions = [rt.action(s) for s in P]
    assert causal_links(actions, t.ids, rt.goal_pos) == t.links
    # A prefix (goal_pos None) has no links into `goal`.
    assert all(unpack_link(k)[2] != GOAL for k in causal_links(actions, t.ids, None))


# ---------------------------------------------------------------- property tests

@st.composite
def plans(draw, task, max_len=6):
    """A random executable step sequence in `task` (a random walk over applicable actions)."""
    state, steps = task.init, []
    for _ in range(draw(st.integers(0, max_len))):
        options = list(task.applicable(state))
        if not options:
            break
        a = options[draw(st.integers(0, len(options) - 1))]
        steps.append(a.name)
        state = a.apply(state)
    return steps


ROBOT_TASK, HUMAN_TASK = tasks(WAIT_PROBLEM)
MASK = ROBOT_TASK.fluent_mask | HUMAN_TASK.fluent_mask
VOCAB = Vocabulary()


def _traces(p, q, mode):
    return (trace(ROBOT_TASK, p, MAPPING.canonical_robot, fluent_mask=MASK, links=mode, vocabulary=VOCAB),
            trace(HUMAN_TASK, q, MAPPING.canonical_human, fluent_mask=MASK, links=mode, vocabulary=VOCAB))


@settings(max_examples=150, deadline=None)
@given(plans(ROBOT_TASK), plans(HUMAN_TASK), st.sampled_from(list(LinkMode)))
def test_distances_lie_in_unit_interval(p, q, mode):
    d = distances(*_traces(p, q, mode), MASK)
    for value in d.vector():
        assert 0.0 <= value <= 1.0
    assert 0.0 <= d.composite <= 3.0


@settings(max_examples=100, deadline=None)
@given(plans(ROBOT_TASK), st.sampled_from(list(LinkMode)))
def test_identical_plans_are_at_distance_zero(p, mode):
    a = trace(ROBOT_TASK, p, fluent_mask=MASK, links=mode, vocabulary=VOCAB)
    b = trace(ROBOT_TASK, list(p), fluent_mask=MASK, links=mode, vocabulary=VOCAB)
    assert distances(a, b, MASK).composite == 0.0


@settings(max_examples=150, deadline=None)
@given(plans(ROBOT_TASK), plans(ROBOT_TASK), st.sampled_from(list(LinkMode)))
def test_every_distance_is_symmetric(p, q, mode):
    a = trace(ROBOT_TASK, p, fluent_mask=MASK, links=mode, vocabulary=VOCAB)
    b = trace(ROBOT_TASK, q, fluent_mask=MASK, links=mode, vocabulary=VOCAB)
    assert distances(a, b, MASK) == distances(b, a, MASK)


@given(st.frozensets(st.integers(0, 20)), st.frozensets(st.integers(0, 20)))
def test_jaccard_matches_exact_fractions(a, b):
    expected = Fraction(0) if not (a | b) else 1 - Fraction(len(a & b), len(a | b))
    assert jaccard_distance(a, b) == pytest.approx(float(expected), abs=1e-15)
    def bits(s: frozenset[int]) -> int:
        return sum(1 << i for i in s)
    assert state_distance(bits(a), bits(b)) == pytest.approx(float(expected), abs=1e-15)


@given(st.lists(st.integers(0, 255), max_size=6), st.lists(st.integers(0, 255), max_size=6))
def test_sequence_distance_formula(a, b):
    n, m = max(len(a), len(b)), min(len(a), len(b))
    expected = 0.0 if n == 0 else (sum(state_distance(x, y) for x, y in zip(a, b)) + n - m) / n
    assert sequence_distance(a, b, 0xFF) == pytest.approx(expected)
    assert sequence_distance(a, b, 0xFF) == sequence_distance(b, a, 0xFF)


@settings(max_examples=60, deadline=None)
@given(plans(ROBOT_TASK), st.lists(plans(HUMAN_TASK), min_size=1, max_size=5))
def test_features_pick_the_first_least_composite_expected_plan(p, expected):
    f = features(ROBOT_TASK, HUMAN_TASK, p, expected, MAPPING, vocabulary=VOCAB)
    composites = [distances(*_traces(p, q, LinkMode.NGUYEN), MASK).composite for q in expected]
    least = min(composites)
    assert f.expected_index == next(i for i, c in enumerate(composites) if c <= least + 1e-12)
    assert f.distances.composite == composites[f.expected_index]
    assert f.expected_plan == tuple(expected[f.expected_index]) and f.expected_count == len(expected)
