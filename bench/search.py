"""Reconciliation search speed: the compiled loop against the Python loop, the naive search, and SymK.

    .venv/bin/python bench/search.py [--repeats 3] [--naive-nodes 2000] [--skip-symk] [--only NAME]

For each problem it prints, as medians over `--repeats` runs in this one process:
- the search (planner.reconcile, its loop compiled: planner.compiled_search): nodes expanded per
  second, peak traced memory of one run (tracemalloc, in a separate run: tracing slows Python down);
- the same search with its Python loop (`engine="python"`), interleaved with the compiled runs:
  the ratio is the speed-up of the compiled loop, and both must find the same candidates (checked);
- on the three featured problems only (it takes minutes), the naive search: the same Algorithm 1
  with the same order (h, then generation order) but the textbook heuristic: per node the whole
  prefix is re-traced with planner.distances, compared with its M_H prefix', and scikit-learn's
  `predict` is called once (candidates: `distances.features` and one `predict`). It is run for the
  first `--naive-nodes` expansions, and the fast search is also timed on those same first nodes,
  so the ratio compares equal work; both must find the same candidates there (checked);
- SymK's cost-bounded loopless enumeration (`symk_bd(simple=true, ...)`) listing the same plans,
  wall-clock time of the driver (median of `--repeats` runs), and whether its plan count equals ours.
A table at the end gives per problem the compiled rate, the ratio to the Python loop and to SymK,
against the goals (250,000 nodes/s, 10x SymK).

Problems: every test problem of the car and the delivery studies (against the M_H of the
published questionnaire answers; the bound admits the cheapest expected plan M_R can run, and at
least the optimal cost + 3, as the must-show test sets it), and a synthetic grid (robot hops and a
beacon M_H does not expect, an island M_H cannot reach) with more than 10^5 loopless prefixes
within the bound. The model is a 100-tree random forest for all of them (the most expensive kind
to call; the learning stage may pick a cheaper one, e.g. Ridge, which runs the Python loop).
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass
from heapq import heappop, heappush
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "planner"))

from planner.compiled_model import compile_model  # noqa: E402
from planner.distances import Vocabulary, distances, features, trace  # noqa: E402
from planner.grounding import ground_pair  # noqa: E402
from planner.mapping import IDENTITY, ActionMapping  # noqa: E402
from planner.pddl import parse_domain, parse_problem  # noqa: E402
from planner.reconcile import ReconcileBudget, ReconcileResult, SearchInput, expected_plans, reconcile  # noqa: E402
from planner.task import Task  # noqa: E402


@dataclass(frozen=True)
class BenchProblem:
    name: str
    robot_text: str
    human_text: str
    problem_text: str
    max_cost: int
    mapping: ActionMapping = IDENTITY


def synthetic_problems() -> list[BenchProblem]:
    from reconcile_fixtures import HUMAN, ROBOT, grid_problem

    return [BenchProblem("grid 4x3 + beacon, C=10", ROBOT, HUMAN, grid_problem(4, 3, beacon_goal=True), 10)]


#: The car problems with the largest search spaces: the naive search is compared on these.
FEATURED = ("car move-over-5", "car park-left-3", "grid 4x3")


def study_problems(slug: str) -> list[BenchProblem]:
    """Every test problem of a study, against the M_H of the published questionnaire answers
    (car; the delivery study has no questionnaire: its own M_H); the bound admits the cheapest
    expected plan M_R can run, and at least the optimal cost + 3 (as the must-show test sets it)."""
    from planner.pddl.printer import print_domain
    from planner.search import all_optimal_plans, optimal_plan
    from planner.study import load_study, reference_human
    from planner.validate import validate

    study = load_study(ROOT / "studies" / slug)
    human, _ = reference_human(study)
    mapping = study.mapping.for_human(human)
    out = []
    for problem in (p for p in study.problems if p.split == "test"):
        robot_task, human_task = ground_pair(study.robot, human, problem.problem)
        optimal = optimal_plan(robot_task).cost or 0
        runnable = [validate(robot_task, e).cost for e in all_optimal_plans(human_task).plans
                    if validate(robot_task, e).valid]
        bound = max([optimal + 3] + ([min(runnable)] if runnable else []))
        out.append(BenchProblem(f"{slug} {problem.name}, C={bound}", study.robot_text, print_domain(human),
                                problem.text, bound, mapping))
    return out


def _tasks(robot_text: str, human_text: str, problem_text: str) -> tuple[Task, Task]:
    robot = parse_domain(robot_text, "robot.pddl")
    human = parse_domain(human_text, "human.pddl")
    return ground_pair(robot, human, parse_problem(problem_text, "problem.pddl", robot))


def forest() -> object:
    """A 100-tree forest, the size the learning stage's grid search picks among (25 or 75)+."""
    from sklearn.ensemble import RandomForestRegressor

    rng = np.random.default_rng(0)
    X = rng.random((400, 3))
    y = np.clip(1 - 0.5 * X[:, 0] - 0.3 * X[:, 1] - 0.4 * X[:, 2] + rng.normal(0, 0.05, 400), 0, 1)
    return RandomForestRegressor(n_estimators=100, random_state=0).fit(X, y)


def ridge_model() -> object:
    from sklearn.linear_model import Ridge

    rng = np.random.default_rng(0)
    X = rng.random((400, 3))
    return Ridge(alpha=1.0).fit(X, 1 - 0.5 * X[:, 0] - 0.3 * X[:, 1] - 0.4 * X[:, 2])


# ------------------------------------------------------------------------------------ naive search

def naive_search(robot: Task, human: Task, estimator: object, plans: tuple, mapping: ActionMapping,
                 max_cost: int, max_nodes: int) -> tuple[list[tuple[str, ...]], int, int, float]:
    """Algorithm 1 on prefixes, textbook style: re-trace every prefix, one `predict` per node."""
    start = time.perf_counter()
    mask = robot.fluent_mask | human.fluent_mask
    vocabulary = Vocabulary()
    human_paths = _human_paths(human)
    predict = estimator.predict  # type: ignore[attr-defined]

    def h(prefix: list[str], state: int) -> float:
        q = human_paths.get(state)
        if q is None:
            x = (1.0, 1.0, 1.0)
        else:
            r = trace(robot, prefix, mapping.canonical_robot, fluent_mask=mask, goal_links=False,
                      vocabulary=vocabulary)
            e = trace(human, q, mapping.canonical_human, fluent_mask=mask, goal_links=False,
                      vocabulary=vocabulary)
            x = distances(r, e, mask).vector()
        return float(predict(np.asarray([x]))[0])

    root = (None, "", robot.init, 0)
    heap: list = [(-math.inf, 0, root)]
    counter = 1
    nodes = evaluations = 0
    found: list[tuple[str, ...]] = []
    while heap and nodes < max_nodes:
        _, _, node = heappop(heap)
        nodes += 1
        prefix, path_states = [], {node[2]}
        n = node
        while n[0] is not None:
            prefix.append(n[1])
            n = n[0]
            path_states.add(n[2])
        prefix.reverse()
        if robot.is_goal(node[2]):
            f = features(robot, human, prefix, plans, mapping, vocabulary=vocabulary)
            predict(np.asarray([f.distances.vector()]))
            found.append(tuple(prefix))
        for a in robot.applicable(node[2]):
            child = a.apply(node[2])
            if node[3] + a.cost > max_cost or child in path_states:
                continue
            score = h(prefix + [a.name], child)
            evaluations += 1
            heappush(heap, (-score, counter, (node, a.name, child, node[3] + a.cost)))
            counter += 1
    return found, nodes, evaluations, time.perf_counter() - start


def _human_paths(human: Task) -> dict[int, tuple[str, ...]]:
    """A cost-optimal M_H path to every reachable state (Dijkstra, FIFO ties like HumanPaths)."""
    g = {human.init: 0}
    parent: dict[int, tuple[int, str]] = {}
    heap = [(0, 0, human.init)]
    k = 1
    done: dict[int, tuple[str, ...]] = {}
    while heap:
        d, _, s = heappop(heap)
        if s in done or d > g[s]:
            continue
        done[s] = () if s == human.init else done[parent[s][0]] + (parent[s][1],)
        for a in human.applicable(s):
            t = a.apply(s)
            if t not in g or d + a.cost < g[t]:
                g[t] = d + a.cost
                parent[t] = (s, a.name)
                heappush(heap, (d + a.cost, k, t))
                k += 1
    return done


# ------------------------------------------------------------------------------------------ symk

def symk_seconds(p: BenchProblem) -> tuple[float, int] | None:
    try:
        import up_symk
    except ImportError:
        return None
    driver = Path(up_symk.__file__).parent / "symk" / "fast-downward.py"
    with tempfile.TemporaryDirectory() as tmp:
        Path(tmp, "domain.pddl").write_text(p.robot_text)
        Path(tmp, "problem.pddl").write_text(p.problem_text)
        # SymK lists every plan of cost < bound and some of cost == bound: ask for < C + 1, count <= C
        search = ("symk_bd(simple=true,plan_selection=top_k(num_plans=100000000,dump_plans=true),"
                  f"bound={p.max_cost + 1})")
        t = time.perf_counter()
        run = subprocess.run([sys.executable, str(driver), "--plan-file", "plan", "domain.pddl", "problem.pddl",
                              "--search", search], cwd=tmp, capture_output=True, text=True, timeout=1800)
        seconds = time.perf_counter() - t
        if run.returncode != 0:
            print(run.stdout[-1000:])
            return None
        count = 0
        for f in Path(tmp).glob("plan*"):
            cost_line = next(x for x in f.read_text().splitlines() if x.startswith("; cost"))
            count += int(cost_line.split("=")[1].split()[0]) <= p.max_cost
        return seconds, count


# ------------------------------------------------------------------------------------------ main

def _median(runs: list[ReconcileResult], f: Callable[[ReconcileResult], float]) -> float:
    return statistics.median(f(r) for r in runs)


@dataclass
class Row:
    """One problem's figures for the summary table."""

    name: str
    nodes: int
    compiled: float
    python: float
    symk: float | None


def bench(p: BenchProblem, repeats: int, naive_nodes: int, skip_symk: bool) -> Row:
    robot, human = _tasks(p.robot_text, p.human_text, p.problem_text)
    est = forest()
    compiled = compile_model(est)
    plans, complete = expected_plans(human)
    print(f"\n== {p.name}: {len(robot.actions)} M_R actions, |E(P_H)| = {len(plans)}", flush=True)

    def fresh() -> SearchInput:  # a new input each run: no cache carried over between runs
        return SearchInput(robot, human, compiled, plans, p.mapping, complete)

    unlimited = ReconcileBudget.unlimited()
    full: list[ReconcileResult] = []
    loop: list[ReconcileResult] = []
    for _ in range(repeats):  # interleaved, so that both see the same load
        full.append(reconcile(fresh(), max_cost=p.max_cost, budget=unlimited))
        loop.append(reconcile(fresh(), max_cost=p.max_cost, budget=unlimited, engine="python"))
    r = full[0]
    assert _same(r, loop[0]), "the compiled and the Python loop differ"
    tracemalloc.start()
    reconcile(fresh(), max_cost=p.max_cost, budget=unlimited)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    nps = _median(full, lambda x: x.nodes / x.seconds)
    loop_nps = _median(loop, lambda x: x.nodes / x.seconds)
    print(f"search (full space): {r.status}, {r.nodes} nodes, {len(r.candidates)} plans, "
          f"{r.model_rows} model rows; median {_median(full, lambda x: x.seconds):.3f}s")
    print(f"  compiled loop {nps:,.0f} nodes/s, Python loop {loop_nps:,.0f} nodes/s ({nps / loop_nps:.1f}x; "
          f"same candidates); peak memory {peak / 2**20:.1f} MiB")

    ridge = compile_model(ridge_model())
    light = [reconcile(SearchInput(robot, human, ridge, plans, p.mapping, complete), max_cost=p.max_cost,
                       budget=unlimited) for _ in range(repeats)]
    print(f"  with a Ridge model instead (the Python loop: its scores are not reproduced in the kernel): "
          f"{_median(light, lambda x: x.nodes / x.seconds):,.0f} nodes/s")

    if naive_nodes and any(p.name.startswith(f) for f in FEATURED):
        n = min(naive_nodes, r.nodes)
        cut_budget = ReconcileBudget(max_nodes=n, time_limit=None, max_solutions=None)
        cut = [reconcile(fresh(), max_cost=p.max_cost, budget=cut_budget) for _ in range(repeats)]
        naive = [naive_search(robot, human, est, plans, p.mapping, p.max_cost, n) for _ in range(repeats)]
        tracemalloc.start()
        naive_search(robot, human, est, plans, p.mapping, p.max_cost, min(n, 300))
        _, naive_peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert sorted(c.plan for c in cut[0].candidates) == sorted(naive[0][0]), "naive and fast searches differ"
        naive_nps = statistics.median(x[1] / x[3] for x in naive)
        cut_nps = _median(cut, lambda x: x.nodes / x.seconds)
        print(f"first {n} nodes: search {cut_nps:,.0f} nodes/s | naive {naive_nps:,.0f} nodes/s "
              f"(peak {naive_peak / 2**20:.1f} MiB over 300 nodes)")
        print(f"  ratio search/naive: {cut_nps / naive_nps:,.1f}x on the same nodes; {nps / naive_nps:,.1f}x "
              f"full-space rate vs naive rate")

    symk = None
    if not skip_symk:
        # As many SymK runs as ours, and their median: one run's time varied by 1.6x here.
        runs = [symk_seconds(p) for _ in range(repeats)]
        if any(s is None for s in runs):
            print("symk: not available")
        else:
            counts = {s[1] for s in runs if s is not None}
            assert len(counts) == 1, f"SymK's plan count varied between runs: {counts}"
            symk, count = statistics.median(s[0] for s in runs if s is not None), counts.pop()
            ours = _median(full, lambda x: x.seconds)
            print(f"symk loopless cost-bounded enumeration: median {symk:.2f}s of {repeats} for {count} plans "
                  f"({'same count' if count == len(r.candidates) else f'ours {len(r.candidates)}'}); "
                  f"search {ours:.3f}s ({symk / ours:.1f}x faster than symk)")
            symk = symk / ours
    return Row(p.name, r.nodes, nps, loop_nps, symk)


def _same(a: ReconcileResult, b: ReconcileResult) -> bool:
    def key(r: ReconcileResult) -> list:
        return [(c.plan, c.cost, c.score, c.distances, c.expected_index, c.nodes) for c in r.candidates]
    return (a.status, a.nodes, a.generated, key(a)) == (b.status, b.nodes, b.generated, key(b))


def summary(rows: list[Row]) -> None:
    print("\n== summary (medians; goals: >= 250,000 nodes/s and >= 10x SymK on each problem)")
    print(f"{'problem':<34} {'nodes':>8} {'compiled n/s':>13} {'Python n/s':>11} {'x Python':>8} "
          f"{'x SymK':>7}  goals")
    for r in rows:
        symk = "-" if r.symk is None else f"{r.symk:.1f}"
        met = r.compiled >= 250_000 and (r.symk is None or r.symk >= 10)
        print(f"{r.name:<34} {r.nodes:>8} {r.compiled:>13,.0f} {r.python:>11,.0f} {r.compiled / r.python:>8.1f} "
              f"{symk:>7}  {'met' if met else 'NOT met'}")
    print(f"median over problems: compiled {statistics.median(r.compiled for r in rows):,.0f} nodes/s, "
          f"{statistics.median(r.compiled / r.python for r in rows):.1f}x the Python loop"
          + ("" if any(r.symk is None for r in rows) else
             f", {statistics.median(r.symk for r in rows):.1f}x SymK"))  # type: ignore[misc]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--naive-nodes", type=int, default=2000, help="0: skip the naive search")
    ap.add_argument("--skip-symk", action="store_true")
    ap.add_argument("--only", default="", help="only problems whose name contains this")
    args = ap.parse_args()
    rows = []
    for p in study_problems("car") + study_problems("delivery") + synthetic_problems():
        if args.only in p.name:
            rows.append(bench(p, args.repeats, args.naive_nodes, args.skip_symk))
    summary(rows)


if __name__ == "__main__":
    main()
