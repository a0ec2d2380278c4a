"""Tiny hand-built planning tasks for the search tests, chosen for what they exercise:
many optimal plans, zero-cost actions and zero-cost cycles, dead ends, unsolvability; and tasks
built without PDDL whose size is a parameter (`chains`, `clique`, `toggles`), for the budgets."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from planner.grounding import ground
from planner.pddl import parse_domain, parse_problem
from planner.pddl.model import Domain, Problem
from planner.task import GroundAction, Task

# n switches, each turned on by `press` or `push` (cost 1 each): n! * 2^n optimal plans.
SWITCHES_DOMAIN = """(define (domain switches) (:requirements :strips :typing)
  (:types switch)
  (:predicates (on ?s - switch))
  (:action press :parameters (?s - switch) :precondition (not (on ?s)) :effect (on ?s))
  (:action push :parameters (?s - switch) :precondition (not (on ?s)) :effect (on ?s)))
"""
SWITCHES_DOMAIN = SWITCHES_DOMAIN.replace(":typing)", ":typing :negative-preconditions)")
SWITCHES_PROBLEM = """(define (problem three) (:domain switches) (:objects s1 s2 s3 - switch)
  (:init) (:goal (and (on s1) (on s2) (on s3))))
"""

# A corridor r1 - r2 - r3 (moves cost 1) with a light toggled for free: at each room the light
# may be toggled once on a loopless plan, so 2^3 optimal plans, two of which toggle after the goal.
CORRIDOR_DOMAIN = """(define (domain corridor) (:requirements :strips :typing :action-costs :negative-preconditions)
  (:types room)
  (:predicates (at ?r - room) (next ?a ?b - room) (light))
  (:functions (total-cost) - number)
  (:action move :parameters (?a ?b - room) :precondition (and (at ?a) (next ?a ?b))
    :effect (and (not (at ?a)) (at ?b) (increase (total-cost) 1)))
  (:action light-on :parameters () :precondition (not (light)) :effect (light))
  (:action light-off :parameters () :precondition (light) :effect (not (light))))
"""
CORRIDOR_PROBLEM = """(define (problem c3) (:domain corridor) (:objects r1 r2 r3 - room)
  (:init (at r1) (next r1 r2) (next r2 r3)) (:goal (at r3)) (:metric minimize (total-cost)))
"""
M12, M23, ON, OFF = "move r1 r2", "move r2 r3", "light-on", "light-off"
CORRIDOR_PLANS = {
    (M12, M23), (M12, M23, ON), (M12, ON, M23), (M12, ON, M23, OFF),
    (ON, M12, M23), (ON, M12, M23, OFF), (ON, M12, OFF, M23), (ON, M12, OFF, M23, ON),
}

# A token rotating for free around a ring p1 -> p2 -> p3 -> p1; `finish` (cost 1) needs the token
# at p2 or p3. Zero-cost cycles before and after the goal: loopless plans must stop going round.
RING_DOMAIN = """(define (domain ring) (:requirements :strips :typing :action-costs)
  (:types pos)
  (:predicates (token ?p - pos) (succ ?a ?b - pos) (exit ?p - pos) (done))
  (:functions (total-cost) - number)
  (:action rotate :parameters (?a ?b - pos) :precondition (and (token ?a) (succ ?a ?b))
    :effect (and (not (token ?a)) (token ?b)))
  (:action finish :parameters (?p - pos) :precondition (and (token ?p) (exit ?p))
    :effect (and (done) (increase (total-cost) 1))))
"""
RING_PROBLEM = """(define (problem r) (:domain ring) (:objects p1 p2 p3 - pos)
  (:init (token p1) (succ p1 p2) (succ p2 p3) (succ p3 p1) (exit p2) (exit p3)) (:goal (done))
  (:metric minimize (total-cost)))
"""

# Unsolvable: the key is behind the locked door.
LOCKED_DOMAIN = """(define (domain locked) (:requirements :strips)
  (:predicates (has-key) (open) (out))
  (:action unlock :parameters () :precondition (has-key) :effect (open))
  (:action leave :parameters () :precondition (open) :effect (out))
  (:action grab :parameters () :precondition (out) :effect (has-key)))
"""
LOCKED_PROBLEM = "(define (problem l) (:domain locked) (:init) (:goal (out)))"

TINY = {
    "switches": (SWITCHES_DOMAIN, SWITCHES_PROBLEM),
    "corridor": (CORRIDOR_DOMAIN, CORRIDOR_PROBLEM),
    "ring": (RING_DOMAIN, RING_PROBLEM),
    "locked": (LOCKED_DOMAIN, LOCKED_PROBLEM),
}


def tiny_task(name: str) -> Task:
    domain, problem = TINY[name]
    d = parse_domain(domain, f"{name}-domain.pddl")
    return ground(d, parse_problem(problem, f"{name}.pddl", d))


def write_tiny(name: str, folder: Path) -> tuple[Path, Path]:
    """The task's files, for the external planners."""
    domain, problem = TINY[name]
    dp, pp = folder / f"{name}-domain.pddl", folder / f"{name}.pddl"
    dp.write_text(domain, encoding="utf-8")
    pp.write_text(problem, encoding="utf-8")
    return dp, pp


def reachable_states(task: Task) -> dict[int, list[tuple[int, int, int]]]:
    """The whole reachable state space by naive breadth-first search (testing every action):
    state -> [(action index, successor, cost)]. An oracle for the tests, independent of the
    planner's successor generator."""
    graph: dict[int, list[tuple[int, int, int]]] = {}
    frontier = [task.init]
    while frontier:
        nxt = []
        for s in frontier:
            if s in graph:
                continue
            out = [(i, a.apply(s), a.cost) for i, a in enumerate(task.actions) if a.applicable(s)]
            graph[s] = out
            nxt.extend(t for _, t, _ in out if t not in graph)
        frontier = nxt
    return graph


def exact_cost_to_go(task: Task, graph: dict[int, list[tuple[int, int, int]]]) -> dict[int, int]:
    """h* of every state that can reach a goal, by Bellman-Ford-style relaxation (no heap, so it
    shares no code with the planner)."""
    h = {s: 0 for s in graph if task.is_goal(s)}
    changed = True
    while changed:
        changed = False
        for s, out in graph.items():
            for _, t, c in out:
                if t in h and (s not in h or h[t] + c < h[s]):
                    h[s] = h[t] + c
                    changed = True
    return h


def loopless_plans(task: Task, bound: int) -> Iterator[tuple[str, ...]]:
    """Every loopless plan of cost <= bound, by exhaustive depth-first search (tiny tasks only)."""
    def dfs(state: int, cost: int, path: list[str], seen: set[int]) -> Iterator[tuple[str, ...]]:
        if task.is_goal(state):
            yield tuple(path)
        for a in task.actions:
            if a.applicable(state):
                t = a.apply(state)
                if t not in seen and cost + a.cost <= bound:
                    seen.add(t)
                    path.append(a.name)
                    yield from dfs(t, cost + a.cost, path, seen)
                    path.pop()
                    seen.remove(t)

    yield from dfs(task.init, 0, [], {task.init})


def _task(name: str, atoms: list[str], init: set[str], goal: set[str],
          actions: list[tuple[str, set[str], set[str], set[str], int]]) -> Task:
    """A task from (name, pre, add, delete, cost) actions over named atoms (no PDDL)."""
    index = {a: i for i, a in enumerate(atoms)}

    def bits(names: set[str]) -> int:
        return sum(1 << index[a] for a in names)

    ground = [GroundAction(n, n.split()[0], tuple(n.split()[1:]), bits(pre), 0, bits(add), bits(dele), cost)
              for n, pre, add, dele, cost in sorted(actions)]
    fluent = 0
    for a in ground:
        fluent |= a.add | a.delete
    return Task(tuple(atoms), bits(init), bits(goal), 0, tuple(ground), fluent, Domain(name), Problem(name, name))


def chains(n_chains: int, length: int) -> Task:
    """`n_chains` independent chains of `length` unit steps, every chain to be walked to its end:
    LM-cut finds n_chains * length landmarks one by one, each cut rescanning the whole relaxed
    task, so one evaluation of the initial state costs about (n_chains * length)^2."""
    atoms, actions = [], []
    for c in range(n_chains):
        atoms += [f"(at c{c} {i})" for i in range(length + 1)]
        actions += [(f"step c{c} {i}", {f"(at c{c} {i})"}, {f"(at c{c} {i + 1})"}, {f"(at c{c} {i})"}, 1)
                    for i in range(length)]
    return _task("chains", atoms, {f"(at c{c} 0)" for c in range(n_chains)},
                 {f"(at c{c} {length})" for c in range(n_chains)}, actions)


def clique(k: int) -> Task:
    """A token moving for free between any two of k places; `finish` (cost 1) at place 0 ends it.
    Loopless plans may wander before and after finishing, and every path that leaves place 0
    without finishing is a dead branch: it can never come back to finish, yet every state on it
    can reach a goal at cost C* = 1 (through states already on the path). (k-2)! dead paths."""
    atoms = [f"(at p{i})" for i in range(k)] + ["(done)"]
    actions = [(f"move p{i} p{j}", {f"(at p{i})"}, {f"(at p{j})"}, {f"(at p{i})"}, 0)
               for i in range(k) for j in range(k) if i != j]
    actions.append(("finish", {"(at p0)"}, {"(done)"}, set(), 1))
    return _task("clique", atoms, {"(at p1)"}, {"(done)"}, actions)


def toggles(n: int) -> Task:
    """n switches toggled for free, `finish` (cost 1) once all are on: 2^n states at g = 0, every
    one in the optimal region, so the region (states, edges) needs memory that grows with 2^n."""
    atoms = [f"(on s{i})" for i in range(n)] + ["(done)"]
    actions = [(f"on s{i}", set(), {f"(on s{i})"}, set(), 0) for i in range(n)]
    actions += [(f"off s{i}", {f"(on s{i})"}, set(), {f"(on s{i})"}, 0) for i in range(n)]
    actions.append(("finish", set(atoms[:-1]), {"(done)"}, set(), 1))
    return _task("toggles", atoms, set(), {"(done)"}, actions)
