"""Reconciliation search (planner/reconcile.py): exactness, heuristic, scoring, streaming, budgets."""

from __future__ import annotations

import math
import subprocess
import sys
import tempfile
from heapq import heappop, heappush
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.ensemble import RandomForestRegressor
from sklearn.linear_model import Ridge
from sklearn.tree import DecisionTreeRegressor

from planner.compiled_model import compile_model
from planner.distances import Vocabulary, distances, features, trace
from planner.errors import PlannerError
from planner.incremental import HumanPaths
from planner.reconcile import (
    UNREACHABLE_FEATURES,
    Candidate,
    ReconcileBudget,
    ReconcileResult,
    SearchInput,
    expected_plans,
    reconcile,
)
from planner.task import Task
from planner.validate import validate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from reconcile_fixtures import ROBOT, grid_problem, grid_tasks  # noqa: E402


def _forest() -> RandomForestRegressor:
    rng = np.random.default_rng(0)
    X = rng.random((300, 3))
    y = np.clip(1.0 - 0.5 * X[:, 0] - 0.3 * X[:, 1] - 0.4 * X[:, 2] + rng.normal(0, 0.05, 300), 0, 1)
    return RandomForestRegressor(n_estimators=30, max_depth=7, random_state=0).fit(X, y)


def _tree() -> DecisionTreeRegressor:
    rng = np.random.default_rng(2)
    X = rng.random((200, 3))
    return DecisionTreeRegressor(max_depth=6, random_state=0).fit(X, 1.0 - X.mean(axis=1))


def _ridge() -> Ridge:
    rng = np.random.default_rng(1)
    X = rng.random((100, 3))
    return Ridge(alpha=0.1).fit(X, 1.0 - X.sum(axis=1) / 3)


def _input(robot: Task, human: Task, estimator: object) -> SearchInput:
    plans, complete = expected_plans(human)
    return SearchInput(robot, human, compile_model(estimator), plans, expected_complete=complete)


def brute_force_plans(task: Task, max_cost: int) -> set[tuple[str, ...]]:
    """Every loopless plan of cost <= max_cost, by plain depth-first search (independent code)."""
    found: set[tuple[str, ...]] = set()

    def dfs(state: int, cost: int, path: list[str], seen: set[int]) -> None:
        if task.is_goal(state):
            found.add(tuple(path))
        for a in task.applicable(state):
            nxt = a.apply(state)
            if nxt in seen or cost + a.cost > max_cost:
                continue
            seen.add(nxt)
            path.append(a.name)
            dfs(nxt, cost + a.cost, path, seen)
            path.pop()
            seen.remove(nxt)

    dfs(task.init, 0, [], {task.init})
    return found


def optimal_costs(task: Task) -> dict[int, int]:
    """Dijkstra from I over every reachable state (independent of HumanPaths)."""
    dist = {task.init: 0}
    heap = [(0, 0, task.init)]
    k = 1
    while heap:
        d, _, s = heappop(heap)
        if d > dist[s]:
            continue
        for a in task.applicable(s):
            t = a.apply(s)
            if d + a.cost < dist.get(t, math.inf):
                dist[t] = d + a.cost
                heappush(heap, (d + a.cost, k, t))
                k += 1
    return dist


@pytest.mark.parametrize("size,max_cost", [((3, 2), 7), ((3, 3), 8), ((2, 2), 9)])
def test_unbudgeted_search_finds_exactly_every_loopless_plan_within_the_bound(size, max_cost) -> None:
    robot, human = grid_tasks(*size, beacon_goal=True)
    result = reconcile(_input(robot, human, _forest()), max_cost=max_cost, budget=ReconcileBudget.unlimited())
    found = [c.plan for c in result.candidates]
    assert result.status == "complete"
    assert len(found) == len(set(found))
    assert set(found) == brute_force_plans(robot, max_cost)
    for c in result.candidates:
        run = validate(robot, c.plan)
        assert run.valid and run.cost == c.cost <= max_cost


def _symk_plans(domain: str, problem: str, max_cost: int) -> set[tuple[str, ...]]:
    """SymK's cost-bounded loopless (simple) top-k enumeration, run through the up_symk driver."""
    up_symk = pytest.importorskip("up_symk")
    driver = Path(up_symk.__file__).parent / "symk" / "fast-downward.py"
    with tempfile.TemporaryDirectory() as tmp:
        d, p = Path(tmp, "domain.pddl"), Path(tmp, "problem.pddl")
        d.write_text(domain)
        p.write_text(problem)
        # SymK's bound: every plan of cost < bound, plus SOME of cost == bound (those its last layer
        # reconstructs): on the 4x3 grid bound=10 gives 9517 of the 10908 plans of cost <= 10. So ask
        # for cost < C + 1 and drop the extras of cost C + 1 it reports.
        search = ("symk_bd(simple=true,plan_selection=top_k(num_plans=10000000,dump_plans=true),"
                  f"bound={max_cost + 1})")
        run = subprocess.run([sys.executable, str(driver), "--plan-file", "plan", str(d), str(p), "--search", search],
                             cwd=tmp, capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stdout[-2000:]
        plans = set()
        for f in Path(tmp).glob("plan*"):
            lines = f.read_text().splitlines()
            cost = int(next(line for line in lines if line.startswith("; cost")).split("=")[1].split()[0])
            if cost <= max_cost:
                plans.add(tuple(line.strip()[1:-1].strip() for line in lines if line.strip().startswith("(")))
        return plans


@pytest.mark.slow
def test_the_plan_set_equals_symk_cost_bounded_loopless_enumeration() -> None:
    problem = grid_problem(3, 3, beacon_goal=True)
    robot, human = grid_tasks(3, 3, beacon_goal=True)
    result = reconcile(_input(robot, human, _forest()), max_cost=8, budget=ReconcileBudget.unlimited())
    ours = {c.plan for c in result.candidates}
    assert len(ours) > 100
    assert ours == _symk_plans(ROBOT, problem, 8)


def test_heuristic_is_exp_of_the_distances_to_a_cost_optimal_human_prefix() -> None:
    robot, human = grid_tasks(3, 2)
    estimator = _forest()
    inp = _input(robot, human, estimator)
    paths = HumanPaths(inp.space, human)
    best = optimal_costs(human)
    mask = robot.fluent_mask | human.fluent_mask
    vocabulary = Vocabulary()
    seen: list[tuple] = []
    reconcile(inp, max_cost=7, budget=ReconcileBudget.unlimited(), observe=lambda p, x, h: seen.append((p, x, h)))
    assert len(seen) > 200
    unreachable = 0
    for prefix, x, h in seen:
        state = validate(robot, prefix).states[-1]
        expected_prefix = paths.path(state)
        if expected_prefix is None:
            assert state not in best
            assert x == UNREACHABLE_FEATURES
            unreachable += 1
        else:
            assert validate(human, expected_prefix).cost == best[state]
            assert validate(human, expected_prefix).states[-1] == state
            r = trace(robot, prefix, fluent_mask=mask, goal_links=False, vocabulary=vocabulary)
            q = trace(human, expected_prefix, fluent_mask=mask, goal_links=False, vocabulary=vocabulary)
            assert x == distances(r, q, mask).vector()
        assert h == estimator.predict(np.asarray([x]))[0]
    assert unreachable > 0  # the island: only a robot hop gets there


def test_unreachable_states_get_exp_of_the_maximal_distances() -> None:
    robot, human = grid_tasks(3, 2)
    estimator = _ridge()
    seen: list[tuple] = []
    reconcile(_input(robot, human, estimator), max_cost=4, budget=ReconcileBudget.unlimited(),
              observe=lambda p, x, h: seen.append((p, x, h)))
    island = [(p, x, h) for p, x, h in seen if p and p[-1] == "hop c0-0 island"]
    assert island
    for _, x, h in island:
        assert x == (1.0, 1.0, 1.0)
        assert h == estimator.predict(np.asarray([[1.0, 1.0, 1.0]]))[0]


@pytest.mark.parametrize("make", [_forest, _ridge])
def test_candidates_are_scored_against_the_expected_plans(make) -> None:
    robot, human = grid_tasks(3, 3, beacon_goal=True)
    estimator = make()
    inp = _input(robot, human, estimator)
    result = reconcile(inp, max_cost=8, budget=ReconcileBudget.unlimited())
    assert result.candidates
    for c in result.candidates:
        f = features(robot, human, c.plan, inp.expected_plans)
        assert c.distances == f.distances
        assert c.expected_index == f.expected_index
        assert c.score == estimator.predict(np.asarray([f.distances.vector()]))[0]


def test_ranked_best_first_and_streamed_scores_strictly_increase() -> None:
    robot, human = grid_tasks(3, 3, beacon_goal=True)
    streamed = []
    result = reconcile(_input(robot, human, _forest()), max_cost=9, budget=ReconcileBudget.unlimited(),
                       on_improvement=streamed.append)
    keys = [(-c.score, c.cost) for c in result.candidates]
    assert keys == sorted(keys)
    assert streamed == list(result.improvements)
    scores = [c.score for c in streamed]
    assert all(a < b for a, b in zip(scores, scores[1:]))
    assert streamed[-1].score == result.candidates[0].score
    # each improvement was, when found, better than every candidate found before it
    by_nodes = sorted(result.candidates, key=lambda c: c.nodes)
    for imp in streamed:
        assert all(c.score < imp.score for c in by_nodes if c.nodes < imp.nodes)
    assert [c.nodes for c in streamed] == sorted(c.nodes for c in streamed)


def test_budgets_stop_cleanly_with_what_was_found() -> None:
    robot, human = grid_tasks(3, 3, beacon_goal=True)
    inp = _input(robot, human, _forest())
    full = reconcile(inp, max_cost=9, budget=ReconcileBudget.unlimited())
    assert full.nodes > 500
    by_nodes = reconcile(inp, max_cost=9, budget=ReconcileBudget(max_nodes=300, time_limit=None, max_solutions=None))
    assert by_nodes.status == "node_limit" and by_nodes.nodes == 300
    # deterministic: the cut search found exactly what the full one had found by node 300
    assert {c.plan for c in by_nodes.candidates} == {c.plan for c in full.candidates if c.nodes <= 300}
    by_solutions = reconcile(inp, max_cost=9, budget=ReconcileBudget(max_nodes=None, time_limit=None, max_solutions=5))
    assert by_solutions.status == "solution_limit" and len(by_solutions.candidates) == 5
    by_time = reconcile(inp, max_cost=9, budget=ReconcileBudget(max_nodes=None, time_limit=0.0, max_solutions=None))
    assert by_time.status == "time_limit" and by_time.nodes < full.nodes


def test_default_budget_is_finite_and_bad_budgets_are_refused() -> None:
    b = ReconcileBudget()
    assert b.max_nodes is not None and b.time_limit is not None and b.max_solutions is not None
    with pytest.raises(PlannerError, match="max_nodes"):
        ReconcileBudget(max_nodes=-1)
    robot, human = grid_tasks(2, 2)
    with pytest.raises(PlannerError, match="max_cost"):
        reconcile(_input(robot, human, _ridge()), max_cost=-1)


def test_bound_below_every_plan_finds_nothing_and_says_complete() -> None:
    robot, human = grid_tasks(3, 2)
    result = reconcile(_input(robot, human, _ridge()), max_cost=2, budget=ReconcileBudget.unlimited())
    assert result.status == "complete" and result.candidates == () and result.best is None


def test_a_goal_node_is_still_expanded() -> None:
    """With the beacon free to toggle at the goal, plans extend other plans."""
    robot, human = grid_tasks(2, 1)
    result = reconcile(_input(robot, human, _ridge()), max_cost=3, budget=ReconcileBudget.unlimited())
    plans = {c.plan for c in result.candidates}
    assert ("move c0-0 c1-0",) in plans
    assert ("move c0-0 c1-0", "beacon-on") in plans


# ------------------------------------------------------------------------ must show (the studies)

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _trained_on_synthetic_labels(study):  # type: ignore[no-untyped-def]
    """M_H after the published questionnaire answers, and Exp trained on simulated participants'
    labels of the study's training plans against that M_H (the platform's own train(), on the
    learning tests' small grids: the default grids' search took 8 of this test's 13 s, and which
    parameters win is test_learning's subject, not this one's)."""
    from test_learning import small_grids

    from planner.features import build_features
    from planner.learning import train
    from planner.pddl.printer import print_domain
    from planner.study import reference_human
    from planner.synthetic import simulate_labels

    human, _ = reference_human(study)
    labels = simulate_labels(study, participants=4, seed=0, noise=0.1, split="train", human=human)
    rows = build_features(study, labels, human=human, human_text=print_domain(human))
    report = train([(r.action, r.causal_link, r.state_sequence) for r in rows], [r.score for r in rows],
                   [r.problem for r in rows], seed=0, grids=small_grids())
    return human, report.estimator


@pytest.mark.slow
@pytest.mark.parametrize("slug", ["car", "delivery"])
def test_most_explicable_plan_differs_from_the_optimal_one_where_that_is_not_expected(slug: str) -> None:
    """On every test problem: the best candidate never scores below Fast Downward's cost-optimal
    M_R plan, and differs from it wherever that plan is not one of E(P_H). The bound admits the
    cheapest expected plan that M_R can run (at least optimal cost + 3), as a researcher would set it."""
    from planner.fast_downward import solve
    from planner.grounding import ground_pair
    from planner.reconcile import score_plan
    from planner.study import load_study

    study = load_study(STUDIES / slug)
    human, estimator = _trained_on_synthetic_labels(study)
    mapping = study.mapping.for_human(human)
    compiled = compile_model(estimator)
    not_expected = 0
    for problem in (p for p in study.problems if p.split == "test"):
        robot, human_task = ground_pair(study.robot, human, problem.problem)
        plans, complete = expected_plans(human_task)
        inp = SearchInput(robot, human_task, compiled, plans, mapping, complete)
        fd = solve(study.root / "robot.pddl", problem.path, time_limit=60)
        assert fd.status == "solved" and fd.plan is not None and fd.cost is not None
        optimal = score_plan(inp, fd.plan)
        runnable = [validate(robot, e).cost for e in plans if validate(robot, e).valid]
        bound = max([fd.cost + 3] + ([min(runnable)] if runnable else []))
        result = reconcile(inp, max_cost=bound, budget=ReconcileBudget(max_nodes=300_000, time_limit=60, max_solutions=None))
        best = result.best
        assert best is not None, problem.name
        assert best.score >= optimal.score, problem.name
        assert best.score == estimator.predict(np.asarray([best.distances.vector()]))[0]
        if tuple(mapping.canonical_robot(s) for s in fd.plan) not in set(plans):
            not_expected += 1
            assert best.plan != tuple(fd.plan), (problem.name, best.score, optimal.score)
    assert not_expected >= 1


def test_the_collector_thresholds_are_restored_after_a_search() -> None:
    import gc

    before = gc.get_threshold()
    robot, human = grid_tasks(2, 2)
    inp = _input(robot, human, _ridge())
    seen = []
    reconcile(inp, max_cost=4, budget=ReconcileBudget.unlimited(), observe=lambda *a: seen.append(gc.get_threshold()))
    assert seen and seen[0][0] >= 100_000
    assert gc.get_threshold() == before

    def boom(_c: object) -> None:
        raise RuntimeError("callback failed")

    with pytest.raises(RuntimeError):
        reconcile(inp, max_cost=4, budget=ReconcileBudget.unlimited(), on_improvement=boom)
    assert gc.get_threshold() == before


@settings(max_examples=25, deadline=None)
@given(width=st.integers(1, 3), height=st.integers(1, 3), bound=st.integers(0, 8), beacon=st.booleans(),
       island=st.booleans(), forest=st.booleans())
def test_exhaustive_search_equals_brute_force_on_random_grids(width: int, height: int, bound: int,
                                                              beacon: bool, island: bool, forest: bool) -> None:
    """Both loops: a forest runs the compiled one, Ridge the Python one."""
    robot, human = grid_tasks(width, height, beacon_goal=beacon, island=island)
    streamed: list = []
    result = reconcile(_input(robot, human, _forest() if forest else _ridge()), max_cost=bound,
                       budget=ReconcileBudget.unlimited(), on_improvement=streamed.append)
    assert result.status == "complete"
    assert sorted(c.plan for c in result.candidates) == sorted(brute_force_plans(robot, bound))
    assert all(a.score < b.score for a, b in zip(streamed, streamed[1:]))


# ------------------------------------------------------- the compiled loop against the Python loop

def _outcome(result: ReconcileResult) -> tuple:
    """Everything a search reports except its timings."""
    def key(c: Candidate) -> tuple:
        return (c.plan, c.cost, c.score, c.distances, c.expected_index, c.nodes)
    return (result.status, result.nodes, result.generated, [key(c) for c in result.candidates],
            [key(c) for c in result.improvements], result.expected_count)


def _both(inp: SearchInput, max_cost: int, budget: ReconcileBudget) -> tuple[ReconcileResult, ReconcileResult]:
    compiled = reconcile(inp, max_cost=max_cost, budget=budget)
    python = reconcile(inp, max_cost=max_cost, budget=budget, engine="python")
    return compiled, python


def test_tree_models_take_the_compiled_loop_and_others_the_python_loop() -> None:
    from planner.compiled_search import supports

    assert supports(compile_model(_forest())) and supports(compile_model(_tree()))
    assert not supports(compile_model(_ridge()))
    robot, human = grid_tasks(2, 2)
    with pytest.raises(PlannerError, match="engine"):
        reconcile(_input(robot, human, _forest()), max_cost=3, engine="fast")  # type: ignore[arg-type]


@settings(max_examples=20, deadline=None)
@given(width=st.integers(1, 4), height=st.integers(1, 3), bound=st.integers(0, 9), beacon=st.booleans(),
       island=st.booleans(), tree=st.booleans(), max_nodes=st.sampled_from([None, 1, 7, 300]),
       max_solutions=st.sampled_from([None, 1, 4, 50]))
def test_the_compiled_loop_reports_exactly_what_the_python_loop_reports(
        width: int, height: int, bound: int, beacon: bool, island: bool, tree: bool, max_nodes: int | None,
        max_solutions: int | None) -> None:
    """Same candidates, scores, features, expected plans, node counts and budget cuts, bit for bit."""
    robot, human = grid_tasks(width, height, beacon_goal=beacon, island=island)
    inp = _input(robot, human, _tree() if tree else _forest())
    budget = ReconcileBudget(max_nodes=max_nodes, time_limit=None, max_solutions=max_solutions)
    compiled, python = _both(inp, bound, budget)
    assert _outcome(compiled) == _outcome(python)


@pytest.mark.slow
@pytest.mark.parametrize("slug", ["car", "delivery"])
def test_the_compiled_loop_equals_the_python_loop_on_every_study_test_problem(slug: str) -> None:
    """The studies' own domains (the car's action mapping, negative preconditions, statics), with
    a forest as `train` keeps it, at the must-show bound (optimal + 3, or the cheapest expected
    plan M_R runs), cut at a node budget that leaves the larger searches partway."""
    from planner.grounding import ground_pair
    from planner.search import optimal_plan
    from planner.study import load_study, reference_human

    study = load_study(STUDIES / slug)
    human, _ = reference_human(study)
    mapping = study.mapping.for_human(human)
    model = compile_model(_forest())
    for problem in (p for p in study.problems if p.split == "test"):
        robot_task, human_task = ground_pair(study.robot, human, problem.problem)
        plans, complete = expected_plans(human_task)
        inp = SearchInput(robot_task, human_task, model, plans, mapping, complete)
        runnable = [validate(robot_task, e).cost for e in plans if validate(robot_task, e).valid]
        bound = max([(optimal_plan(robot_task).cost or 0) + 3] + ([min(runnable)] if runnable else []))
        compiled, python = _both(inp, bound, ReconcileBudget(max_nodes=4000, time_limit=None, max_solutions=None))
        assert compiled.candidates, problem.name
        assert _outcome(compiled) == _outcome(python), problem.name


def test_a_time_limit_stops_the_compiled_loop_cleanly() -> None:
    robot, human = grid_tasks(3, 3, beacon_goal=True)
    inp = _input(robot, human, _forest())
    stopped = reconcile(inp, max_cost=9, budget=ReconcileBudget(max_nodes=None, time_limit=0.0, max_solutions=None))
    assert stopped.status == "time_limit" and stopped.nodes == 0 and stopped.candidates == ()
    streamed: list = []
    none = reconcile(inp, max_cost=9, budget=ReconcileBudget(max_nodes=None, time_limit=None, max_solutions=0),
                     on_improvement=streamed.append)
    assert none.status == "solution_limit" and none.nodes == 0 and streamed == []
