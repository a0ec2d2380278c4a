"""`explicable search`: reconciliation search from the command line, streaming as it goes.

Each plan that beats the best score so far is printed the moment it is found (with `--json`: one
JSON object per line, flushed, with `plan`, `cost`, `score`, `nodes`, `seconds`); then a final
line (`"final": true`) carries the ranked candidates, the search's figures, and the cost-optimal
M_R plan from Fast Downward with its own predicted score, for comparison.

Budgets always apply (finite defaults): `--max-nodes`, `--time-limit` (the search; E(P_H) and
Fast Downward get their own `--time-limit` each), `--max-solutions`; `0` for any of them means
no limit (the web app never passes 0). Exit status: 0 when at least one candidate was found (the final line
says whether the search was exhaustive), 1 when the exhaustive search proved that no plan has
cost <= C, 2 bad input (including a model trained against another M_H without
`--allow-model-mismatch`), 3 when a budget ran out before any candidate was found.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from app.cli import cli
from app.cli.errors import EXIT_NEGATIVE, EXIT_OK, EXIT_TIMEOUT, fail, one_line, reports_planner_errors, warn
from app.cli.options import JsonOption

if TYPE_CHECKING:
    from planner.reconcile import Candidate, PlanScore


def _line(data: dict[str, Any]) -> None:
    """One JSON object on one line, flushed at once: consumers read the stream as it comes."""
    sys.stdout.write(json.dumps(data, ensure_ascii=False) + "\n")
    sys.stdout.flush()


def _candidate(c: Candidate | PlanScore, **extra: Any) -> dict[str, Any]:
    d = c.distances
    out = {"plan": list(c.plan), "cost": c.cost, "score": c.score,
           "distances": {"action": d.action, "causal_link": d.causal_link, "state_sequence": d.state_sequence},
           "expected_index": c.expected_index}
    return out | extra


@cli.command("search")
@reports_planner_errors
def search_command(
    robot: Annotated[Path, typer.Option("--robot", help="M_R domain (PDDL).", show_default=False)],
    human: Annotated[Path, typer.Option("--human", help="M_H domain (PDDL).", show_default=False)],
    problem: Annotated[Path, typer.Option("--problem", help="Problem (PDDL), shared by both.", show_default=False)],
    model: Annotated[Path, typer.Option("--model", help="Model folder written by `explicable train`.",
                                        show_default=False)],
    max_cost: Annotated[int, typer.Option("--max-cost", min=0, help="Cost bound C: plans of cost <= C.",
                                          show_default=False)],
    mapping: Annotated[Path | None, typer.Option("--mapping", help="Action mapping M_H -> M_R (TOML).")] = None,
    max_nodes: Annotated[int, typer.Option("--max-nodes", min=0, help="Expanded-node budget (0: none).")] = 1_000_000,
    time_limit: Annotated[float, typer.Option("--time-limit", min=0.0,
                                              help="Seconds for the search (0: none).")] = 60.0,
    max_solutions: Annotated[int, typer.Option("--max-solutions", min=0,
                                               help="Stop after K candidate plans (0: none).")] = 10_000,
    expected_limit: Annotated[int, typer.Option("--expected-limit", min=1,
                                                help="At most this many expected plans E(P_H).")] = 1000,
    allow_model_mismatch: Annotated[bool, typer.Option(
        "--allow-model-mismatch", help="Use a model trained against another M_H (a warning says so).")] = False,
    no_optimal: Annotated[bool, typer.Option("--no-optimal", help="Skip the Fast Downward comparison plan.")] = False,
    json_output: JsonOption = False,
) -> None:
    """Reconciliation search: every loopless M_R plan of cost <= C, most explicable first.

    With --json: JSON lines, one per improvement, then the final one (see the module docstring)."""
    from planner.learning import FEATURE_COLUMNS, ModelMismatch, check_human_model, load_model
    from planner.mapping import resolve_mapping
    from planner.pddl import load_domain, load_problem
    from planner.reconcile import Budget, prepare, reconcile, score_plan

    robot_domain = load_domain(robot)
    human_domain = load_domain(human)
    task_problem = load_problem(problem, robot_domain)
    action_mapping, unused = resolve_mapping(mapping, robot_domain, human_domain)
    for name in unused:
        warn(f"{mapping}: entry '{name}' does not apply: the human model has no action '{name}'")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        loaded = load_model(model)
        try:
            note = check_human_model(loaded.metadata, human.read_text(encoding="utf-8"), allow_model_mismatch,
                                     warn=False)
        except ModelMismatch as exc:
            fail(f"the model was trained against M_H sha256 {exc.trained[:12]}..., not this M_H (sha256 "
                 f"{exc.current[:12]}...): retrain on features of this M_H, or pass --allow-model-mismatch")
    for w in caught:
        warn(str(w.message))
    if note is not None:
        warn(note)
    if tuple(loaded.metadata.feature_columns) != FEATURE_COLUMNS:
        fail(f"{model}: trained on columns {list(loaded.metadata.feature_columns)}, search computes "
             f"{list(FEATURE_COLUMNS)}")
    search_input = prepare(robot_domain, human_domain, task_problem, loaded.estimator, action_mapping,
                           expected_limit=expected_limit, time_limit=time_limit or None)
    if not search_input.expected_complete:
        warn(f"E(P_H) was cut at {len(search_input.expected_plans)} expected plan(s) (--expected-limit or "
              "--time-limit): features are against that subset")
    budget = Budget(max_nodes or None, time_limit or None, max_solutions or None)

    def stream(c: Candidate) -> None:
        if json_output:
            _line({"plan": list(c.plan), "cost": c.cost, "score": c.score, "nodes": c.nodes,
                   "seconds": round(c.seconds, 6)})
        else:
            typer.echo(f"score {c.score:.4f}  cost {c.cost}  node {c.nodes}  {c.seconds:.3f}s: "
                       + ", ".join(c.plan))
            sys.stdout.flush()

    result = reconcile(search_input, max_cost=max_cost, budget=budget, on_improvement=stream)
    optimal = None if no_optimal else _optimal(robot, problem, time_limit, search_input, score_plan)
    if json_output:
        _line({"final": True, "status": result.status, "nodes": result.nodes, "generated": result.generated,
               "model_rows": result.model_rows, "seconds": round(result.seconds, 6), "max_cost": max_cost,
               "expected_count": result.expected_count, "expected_complete": result.expected_complete,
               "candidates": [_candidate(c, nodes=c.nodes, seconds=round(c.seconds, 6)) for c in result.candidates],
               "optimal": optimal})
    else:
        typer.echo(f"{result.status}: {len(result.candidates)} candidate(s), {result.nodes} nodes expanded, "
                   f"{result.seconds:.3f}s")
        for rank, c in enumerate(result.candidates[:10], start=1):
            typer.echo(f"  {rank}. score {c.score:.4f}  cost {c.cost}: " + ", ".join(c.plan))
        if optimal is not None:
            if optimal.get("plan") is not None:
                typer.echo(f"optimal M_R plan (Fast Downward): score {optimal['score']:.4f}  cost "
                           f"{optimal['cost']}: " + ", ".join(optimal["plan"]))
            else:
                typer.echo(f"optimal M_R plan (Fast Downward): {optimal['status']}")
    if result.candidates:
        raise typer.Exit(EXIT_OK)
    raise typer.Exit(EXIT_NEGATIVE if result.status == "complete" else EXIT_TIMEOUT)


def _optimal(robot: Path, problem: Path, time_limit: float, search_input: Any, score_plan: Any) -> dict[str, Any]:
    """Fast Downward's cost-optimal M_R plan, scored like a candidate; its failure is reported, not fatal."""
    from planner.errors import PlannerError
    from planner.fast_downward import solve

    try:
        fd = solve(robot, problem, time_limit=time_limit if time_limit > 0 else 60.0)
    except PlannerError as exc:
        return {"status": "error", "message": one_line(str(exc)), "plan": None}
    if fd.status != "solved" or fd.plan is None:
        return {"status": fd.status, "plan": None, "seconds": round(fd.seconds, 6)}
    scored = score_plan(search_input, fd.plan)
    return _candidate(scored, status="solved", seconds=round(fd.seconds, 6))
