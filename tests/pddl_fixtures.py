"""Tiny hand-built PDDL that several test directories share, written once here.

Two families:
- the "lane" pair of test_distances (planner), test_features (planner) and test_distance_cli (cli):
  a robot on cells c0 - c1 - c2 and a light. M_R moves without the light and has two waiting
  actions (the car domain's waitAtStopSign1..3 style); M_H expects the light before any move and
  knows one `wait`. The hand-computed distances in those tests depend on every atom here.
- the one-action "blocks" domain `t` of test_pddl_parser (planner) and test_planning_cli (cli);
  the exact line:column of the parse errors those tests expect depends on this text to the byte.

Test modules import it as `from pddl_fixtures import ...` (tests/ is on sys.path via
tests/conftest.py, like ipc_benchmarks). Not from `conftest`: see ipc_benchmarks' docstring.
"""

from __future__ import annotations

_WAIT = "  (:action {name} :parameters (?c - cell) :precondition (and (at ?c){light}) :effect (and (waited)))"


def lane_domain(name: str, *, move_needs_light: bool, waits: dict[str, bool]) -> str:
    """The lane domain `name`; `waits` maps each waiting action's name to whether it needs the light.

    One builder for both models, so M_R and M_H differ exactly where the tests say they do."""
    light = " (light)" if move_needs_light else ""
    wait_actions = "\n".join(_WAIT.format(name=wait, light=" (light)" if needs else "")
                             for wait, needs in waits.items())
    return f"""
(define (domain {name})
  (:requirements :strips :typing :negative-preconditions)
  (:types cell)
  (:predicates (at ?c - cell) (next ?a ?b - cell) (light) (waited))
  (:action lighton :parameters () :precondition (and (not (light))) :effect (and (light)))
  (:action move :parameters (?a ?b - cell)
    :precondition (and (at ?a) (next ?a ?b){light}) :effect (and (at ?b) (not (at ?a))))
{wait_actions})
"""


# M_R: moving needs no light; `wait1` anywhere, `wait2` only in the light.
LANE_ROBOT = lane_domain("lane-r", move_needs_light=False, waits={"wait1": False, "wait2": True})
# M_R with the single waiting action `wait1` (test_features' study maps `wait` to it alone).
LANE_ROBOT_ONE_WAIT = lane_domain("lane-r", move_needs_light=False, waits={"wait1": False})
# M_H: the light before any move, and one `wait`.
LANE_HUMAN = lane_domain("lane-h", move_needs_light=True, waits={"wait": False})
# Reach c2 with the light on; the optimal plans differ only in when the light goes on.
LANE_PROBLEM = """
(define (problem lane-1) (:domain lane-r)
  (:objects c0 c1 c2 - cell)
  (:init (at c0) (next c0 c1) (next c1 c2))
  (:goal (and (at c2) (light))))
"""
# Stop at c1, light on, having waited: where M_R's two waits map onto M_H's one.
LANE_WAIT_PROBLEM = """
(define (problem lane-2) (:domain lane-r)
  (:objects c0 c1 c2 - cell)
  (:init (at c0) (next c0 c1) (next c1 c2))
  (:goal (and (at c1) (light) (waited))))
"""
# The robot-to-human action mapping of the lane pair, as mapping.toml text.
LANE_MAPPING_TOML = '[actions]\nwait = ["wait1", "wait2"]\n'

BLOCKS_DOMAIN = """(define (domain t)
  (:requirements :strips :typing)
  (:types block - object)
  (:predicates (on ?x - block ?y - block) (clear ?x - block))
  (:action move
    :parameters (?x - block ?y - block)
    :precondition (and (clear ?x) (clear ?y))
    :effect (and (on ?x ?y) (not (clear ?y)))))
"""
BLOCKS_PROBLEM = """(define (problem p) (:domain t)
  (:objects a b - block)
  (:init (clear a) (clear b))
  (:goal (and (on a b))))
"""
