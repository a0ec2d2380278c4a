"""Small robot/human model pairs for the reconciliation-search tests (PDDL built inline).

A grid of cells; the robot moves between adjacent cells (cost 1) and may also `hop` two cells
straight ahead (cost 2) and toggle a `beacon` (cost 1). The human model expects moves only, no
hops and a dearer beacon, and no way into the `island` cell, which only a hop reaches: states
there are unreachable in M_H, which the heuristic must still handle.
"""

from __future__ import annotations

from planner.grounding import ground_pair
from planner.pddl import parse_domain, parse_problem
from planner.task import Task


def grid_domain(name: str, *, hops: bool, beacon_cost: int) -> str:
    """The grid domain `name`: moves (cost 1), `hop` (cost 2) when `hops`, a beacon toggled at
    `beacon_cost`. One builder for both models, so they differ only where the docstring says."""
    hop = """
  (:action hop :parameters (?a ?b - cell)
    :precondition (and (at ?a) (hop2 ?a ?b))
    :effect (and (not (at ?a)) (at ?b) (increase (total-cost) 2)))""" if hops else ""
    return f"""
(define (domain {name})
  (:requirements :strips :typing :action-costs)
  (:types cell)
  (:predicates (at ?c - cell) (adj ?a ?b - cell) (hop2 ?a ?b - cell) (beacon))
  (:functions (total-cost) - number)
  (:action move :parameters (?a ?b - cell)
    :precondition (and (at ?a) (adj ?a ?b))
    :effect (and (not (at ?a)) (at ?b) (increase (total-cost) 1))){hop}
  (:action beacon-on :parameters ()
    :precondition (not (beacon))
    :effect (and (beacon) (increase (total-cost) {beacon_cost})))
  (:action beacon-off :parameters ()
    :precondition (beacon)
    :effect (and (not (beacon)) (increase (total-cost) {beacon_cost}))))
"""


ROBOT = grid_domain("grid-robot", hops=True, beacon_cost=1)
HUMAN = grid_domain("grid-human", hops=False, beacon_cost=3)


def grid_problem(width: int, height: int, *, island: bool = True, goal: str | None = None,
                 beacon_goal: bool = False) -> str:
    """A width x height grid; start at c0-0, goal the far corner (or `goal`). With `island`, a cell
    `island` that only a hop from c0-1... reaches, see the module docstring."""
    cells = [f"c{x}-{y}" for y in range(height) for x in range(width)]
    facts = ["(at c0-0)"]
    for y in range(height):
        for x in range(width):
            for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                nx, ny = x + dx, y + dy
                if 0 <= nx < width and 0 <= ny < height:
                    facts.append(f"(adj c{x}-{y} c{nx}-{ny})")
                hx, hy = x + 2 * dx, y + 2 * dy
                if 0 <= hx < width and 0 <= hy < height:
                    facts.append(f"(hop2 c{x}-{y} c{hx}-{hy})")
    if island:
        cells.append("island")
        facts.append("(hop2 c0-0 island)")
        facts.append("(hop2 island c0-0)")
    target = goal or f"c{width - 1}-{height - 1}"
    goals = [f"(at {target})"] + (["(beacon)"] if beacon_goal else [])
    return (f"(define (problem grid-{width}x{height}) (:domain grid-robot)\n"
            f"  (:objects {' '.join(cells)} - cell)\n"
            f"  (:init {' '.join(facts)} (= (total-cost) 0))\n"
            f"  (:goal (and {' '.join(goals)}))\n"
            "  (:metric minimize (total-cost)))\n")


def grid_tasks(width: int = 3, height: int = 2, **kwargs: object) -> tuple[Task, Task]:
    robot = parse_domain(ROBOT, "robot.pddl")
    human = parse_domain(HUMAN, "human.pddl")
    problem = parse_problem(grid_problem(width, height, **kwargs), "problem.pddl", robot)  # type: ignore[arg-type]
    return ground_pair(robot, human, problem)
