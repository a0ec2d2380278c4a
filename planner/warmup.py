"""Compile every numba kernel ahead of use, so that no time limit pays for compilation.

    python -m planner.warmup        (run by `make install`; prints what it compiled and how long)

The kernels are `@njit(cache=True)`: numba compiles one on its first call (seconds each, tens of
seconds under load; all of them together take longer than a short `--time-limit`) and writes the
machine code to its cache, which every later process loads in milliseconds. The first call of a
fresh install would otherwise come inside a user's search: `explicable plan --time-limit 1` then
ran for many seconds, the compilation being part of no loop that watches the clock.

This module makes those first calls ahead of time by running the real entry points on a tiny
task (A* with every heuristic, the optimal-plan enumeration, reconciliation search with every
model kind, compiled and Python loops), so each kernel is compiled for exactly the argument
types that production calls pass: a hand-written call with other types would compile and cache
a specialisation nobody uses. tests/planner/test_warmup.py checks, in a separate numba cache,
that after `run()` the planner's tests compile nothing more.

Where the cache lives (numba's rules): `$NUMBA_CACHE_DIR` when set; otherwise `__pycache__`
beside each kernel's source file when that folder is writable (the editable install of
`make install`: the cache sits in the work tree, ignored by git, and a fresh clone starts
empty); otherwise a per-user folder (`~/.cache/numba`). An entry is keyed by the source file's
path and modification time, so editing a kernel's module recompiles that module's kernels on
their next call: run this again after such an edit before timing anything.

Numba does not see through inlining: `planner.compiled_search`'s kernel inlines functions of
`planner.compiled_states` and `planner.compiled_model`, and its cache entry stays valid when
only those files change, running the old code. So `flush_stale_caches()` (the first step here)
keeps a hash of every kernel module's source beside each cache folder, and when it differs
empties every kernel's cache index (numba's own `flush`, at numba's own cache location) before
anything is compiled again.
"""

from __future__ import annotations

import hashlib
import importlib
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

PLANNER = Path(__file__).resolve().parent
STAMP_NAME = "explicable-kernels.sha256"

# A two-room corridor: the robot may also jump (cost 2) and the human expects walks only, so
# reconciliation search has candidates with and without M_H's expectations.
_ROBOT = """
(define (domain warm-robot)
  (:requirements :strips :typing :action-costs)
  (:types cell)
  (:predicates (at ?c - cell) (next ?a ?b - cell) (far ?a ?b - cell) (lamp))
  (:functions (total-cost) - number)
  (:action walk :parameters (?a ?b - cell)
    :precondition (and (at ?a) (next ?a ?b))
    :effect (and (not (at ?a)) (at ?b) (increase (total-cost) 1)))
  (:action jump :parameters (?a ?b - cell)
    :precondition (and (at ?a) (far ?a ?b))
    :effect (and (not (at ?a)) (at ?b) (increase (total-cost) 2)))
  (:action lamp-on :parameters ()
    :precondition (not (lamp))
    :effect (and (lamp) (increase (total-cost) 1))))
"""
_HUMAN = _ROBOT.replace("warm-robot", "warm-human").replace("(increase (total-cost) 2)", "(increase (total-cost) 5)")
_PROBLEM = """
(define (problem warm-corridor) (:domain warm-robot)
  (:objects c0 c1 c2 c3 - cell)
  (:init (at c0) (next c0 c1) (next c1 c0) (next c1 c2) (next c2 c1) (next c2 c3) (next c3 c2)
         (far c0 c2) (far c1 c3) (= (total-cost) 0))
  (:goal (and (at c3) (lamp)))
  (:metric minimize (total-cost)))
"""


def _models() -> list[object]:
    """One fitted estimator of every kind `compile_model` takes, on the three explicability features."""
    from sklearn.ensemble import AdaBoostRegressor, RandomForestRegressor
    from sklearn.linear_model import Ridge
    from sklearn.tree import DecisionTreeRegressor

    rng = np.random.default_rng(0)
    X = rng.random((40, 3))
    y = X @ np.array([-1.0, -0.5, -2.0]) + 0.1 * rng.random(40)
    return [RandomForestRegressor(n_estimators=10, random_state=0).fit(X, y),
            DecisionTreeRegressor(random_state=0).fit(X, y),
            AdaBoostRegressor(DecisionTreeRegressor(max_depth=2), n_estimators=3, random_state=0).fit(X, y),
            Ridge().fit(X, y)]


_KERNEL = re.compile(r"^@(numba\.)?n?jit\b", re.MULTILINE)


def kernel_modules() -> list[str]:
    """The planner's modules that define numba kernels (a line starting `@njit`), by name."""
    return [".".join(("planner", *path.relative_to(PLANNER).with_suffix("").parts))
            for path in sorted(PLANNER.rglob("*.py")) if _KERNEL.search(path.read_text(encoding="utf-8"))]


def _dispatchers(modules: list[Any]) -> list[Any]:
    from numba.core.dispatcher import Dispatcher

    return [v for module in modules for v in vars(module).values()
            if isinstance(v, Dispatcher) and v.__module__ == module.__name__]


def flush_stale_caches() -> int:
    """Empty every kernel's cache when any kernel module's source changed since the last warm-up
    (see the module docstring); how many kernels' caches were emptied (0: all current)."""
    modules = [importlib.import_module(name) for name in kernel_modules()]
    digest = hashlib.sha256()
    for module in modules:
        digest.update(module.__name__.encode() + b"\0" + Path(module.__file__ or "").read_bytes())
    expected = digest.hexdigest()
    caches = [d._cache for d in _dispatchers(modules) if getattr(d, "_cache", None) is not None]
    stamps = {Path(c.cache_path) / STAMP_NAME for c in caches if c.cache_path}
    if all(stamp.is_file() and stamp.read_text(encoding="utf-8").strip() == expected for stamp in stamps):
        return 0
    for cache in caches:
        cache.flush()
    for stamp in stamps:
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(expected + "\n", encoding="utf-8")
    return len(caches)


def run() -> list[str]:
    """Call every compiled kernel through its production entry points; the steps done, in order."""
    from planner.compiled_model import compile_model
    from planner.compiled_search import EMPTY, _rehashed
    from planner.grounding import ground, ground_pair
    from planner.pddl import parse_domain, parse_problem
    from planner.reconcile import ReconcileBudget, SearchInput, expected_plans, reconcile
    from planner.search import all_optimal_plans, optimal_plan

    robot, human = parse_domain(_ROBOT, "warm-robot.pddl"), parse_domain(_HUMAN, "warm-human.pddl")
    problem = parse_problem(_PROBLEM, "warm-corridor.pddl", robot)
    task = ground(robot, problem)
    flushed = flush_stale_caches()
    done = [f"a kernel module changed: the cache of {flushed} kernels emptied"] if flushed else []
    for heuristic in ("lmcut", "hmax", "blind"):
        # With and without a deadline: the kernels take it as a float either way (inf when none).
        optimal_plan(task, heuristic=heuristic)
        optimal_plan(task, heuristic=heuristic, time_limit=60.0)
        all_optimal_plans(task, heuristic=heuristic, limit=10)
        done.append(f"A* and all optimal plans ({heuristic})")
    robot_task, human_task = ground_pair(robot, human, problem)
    plans, complete = expected_plans(human_task, limit=100)
    rows = np.array([[0.1, 0.2, 0.3], [0.5, 0.5, 0.5]])
    for estimator in _models():
        model = compile_model(estimator)
        model.predict(rows)
        model.predict_one((0.0, 0.0, 0.0))
        model.cell_boundaries()
        inp = SearchInput(robot_task, human_task, model, plans, expected_complete=complete)
        cost = optimal_plan(robot_task).cost or 0
        for engine in ("auto", "python"):
            reconcile(inp, max_cost=cost + 3, budget=ReconcileBudget(max_nodes=10_000, time_limit=60.0),
                      engine=engine)  # type: ignore[arg-type]
        done.append(f"model {model.kind}: predict, reconciliation search (compiled and Python loops)")
    # The compiled loop's hash tables (scores per tree cell: float values; link ids: int values)
    # grow past 512 entries, which no tiny search reaches: grow one of each kind here.
    for values in (np.zeros(4, dtype=np.float64), np.zeros(4, dtype=np.int64)):
        _rehashed(np.full(4, EMPTY, dtype=np.int64), values, 8)
    done.append("the compiled loop's hash tables, grown")
    return done


def main() -> int:
    started = time.perf_counter()
    for step in run():
        print(f"warm-up: {step}")
    print(f"warm-up: numba kernels compiled or loaded from the cache in {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
