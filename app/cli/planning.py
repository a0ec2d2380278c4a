"""`explicable validate` and `explicable plan`: the planning core from the command line.

Exit statuses (shared by every command, see app/cli/errors.py): 0 solved / valid, 1 proven
unsolvable / invalid plan, 2 bad input (one line `file:line:col: message` on stderr), 3 out of
time (or out of another resource). Planner modules are imported inside the commands so that
`explicable --help` and `explicable validate` never import more than they need.
"""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from app.cli import cli
from app.cli.errors import (
    EXIT_BAD_INPUT,
    EXIT_NEGATIVE,
    EXIT_OK,
    EXIT_TIMEOUT,
    fail,
    print_json,
    reports_planner_errors,
)
from app.cli.options import JsonOption

if TYPE_CHECKING:
    from planner.task import Task


class PlannerChoice(str, Enum):
    builtin = "builtin"
    fast_downward = "fast-downward"


class HeuristicChoice(str, Enum):
    lmcut = "lmcut"
    hmax = "hmax"
    blind = "blind"


DomainArg = Annotated[Path, typer.Argument(help="PDDL domain file.", show_default=False)]
ProblemArg = Annotated[Path, typer.Argument(help="PDDL problem file.", show_default=False)]

_EXIT_OF_STATUS = {"solved": EXIT_OK, "unsolvable": EXIT_NEGATIVE, "unsolved": EXIT_NEGATIVE,
                   "timeout": EXIT_TIMEOUT, "limit": EXIT_TIMEOUT}


def load_task(domain: Path, problem: Path) -> Task:
    """Parse, check and ground a domain/problem pair (PDDL errors carry file:line:col)."""
    from planner.grounding import ground
    from planner.pddl import load_domain, load_problem

    d = load_domain(domain)
    return ground(d, load_problem(problem, d))


@cli.command("validate")
@reports_planner_errors
def validate_command(domain: DomainArg, problem: ProblemArg,
                     plan: Annotated[Path, typer.Argument(help="Plan file, one '(action arg ...)' per line.",
                                                          show_default=False)],
                     json_output: JsonOption = False) -> None:
    """Run PLAN from the initial state: the first failing step and atom, whether the goal holds
    at the end, and the plan's cost. Exit 0 when valid, 1 when not."""
    from planner.plans import read_plan
    from planner.validate import validate

    task = load_task(domain, problem)
    result = validate(task, read_plan(plan))
    if json_output:
        print_json({
            "valid": result.valid,
            "cost": result.cost,
            "steps": len(result.steps),
            "failed_step": result.failed_step,
            "failed_action": result.steps[result.failed_step - 1] if result.failed_step else None,
            "failed_atoms": list(result.failed_atoms),
            "unknown_action": result.unknown_action,
            "goal_reached": result.goal_reached,
            "unsatisfied_goals": list(result.unsatisfied_goals),
            "message": result.message,
        })
    else:
        if result.valid:
            typer.echo(result.message)
        else:
            typer.echo(f"Plan invalid: {result.message}")
            if result.failed_step is not None:
                typer.echo(f"  executed {result.failed_step - 1} of {len(result.steps)} step(s), "
                           f"cost so far {result.cost}; the goal was not checked")
            else:
                typer.echo(f"  all {len(result.steps)} step(s) executed, cost {result.cost}; "
                           "goal reached: no")
    raise typer.Exit(EXIT_OK if result.valid else EXIT_NEGATIVE)


@cli.command("plan")
@reports_planner_errors
def plan_command(
    domain: DomainArg,
    problem: ProblemArg,
    planner: Annotated[PlannerChoice, typer.Option("--planner", help="Built-in A* or Fast Downward.")] = (
        PlannerChoice.builtin),
    all_optimal: Annotated[bool, typer.Option("--all-optimal",
                                              help="Every cost-optimal loopless plan (built-in only).")] = False,
    limit: Annotated[int, typer.Option("--limit", min=0, help="At most K plans with --all-optimal.")] = 1000,
    time_limit: Annotated[float, typer.Option("--time-limit", min=0.0,
                                              help="Seconds before giving up (exit 3).")] = 60.0,
    heuristic: Annotated[HeuristicChoice, typer.Option("--heuristic",
                                                       help="Built-in planner's admissible heuristic.")] = (
        HeuristicChoice.lmcut),
    search: Annotated[str | None, typer.Option("--search", help="Fast Downward search, e.g. 'astar(blind())' "
                                               "(default: astar(lmcut()), i.e. --alias seq-opt-lmcut).",
                                               show_default=False)] = None,
    json_output: JsonOption = False,
) -> None:
    """A cost-optimal plan (or all of them). Exit 0 solved, 1 proven unsolvable, 3 out of time."""
    from planner.plans import format_plan

    out: dict[str, Any]
    if planner is PlannerChoice.fast_downward:
        if all_optimal:
            fail("--all-optimal needs --planner builtin: Fast Downward returns one plan", EXIT_BAD_INPUT)
        if time_limit <= 0:
            fail("--time-limit must be positive for Fast Downward", EXIT_BAD_INPUT)
        from planner.fast_downward import DEFAULT_SEARCH, solve

        fd = solve(domain, problem, time_limit=time_limit, search=search or DEFAULT_SEARCH)
        status, plan, cost = fd.status, fd.plan, fd.cost
        out = {"status": status, "cost": cost, "plan": list(plan) if plan is not None else None,
               "planner": planner.value, "seconds": round(fd.seconds, 6), "expanded": fd.expanded}
        plans = None
        complete = None
    else:
        if search is not None:
            fail("--search is a Fast Downward option: add --planner fast-downward", EXIT_BAD_INPUT)
        task = load_task(domain, problem)
        if all_optimal:
            from planner.search import all_optimal_plans

            found = all_optimal_plans(task, limit=limit, time_limit=time_limit, heuristic=heuristic.value)
            status, cost = found.status, found.cost
            plans = found.plans
            complete = found.complete
            plan = plans[0] if plans else None
            seconds = found.seconds
            expanded = None
        else:
            from planner.search import optimal_plan

            result = optimal_plan(task, time_limit=time_limit, heuristic=heuristic.value)
            status, plan, cost, seconds, expanded = (result.status, result.plan, result.cost,
                                                     result.seconds, result.expanded)
            plans = None
            complete = None
        out = {"status": status, "cost": cost, "plan": list(plan) if plan is not None else None,
               "planner": planner.value, "seconds": round(seconds, 6)}
        if expanded is not None:
            out["expanded"] = expanded
    if plans is not None:
        out["plans"] = [list(p) for p in plans]
        out["complete"] = complete
    if json_output:
        print_json(out)
    else:
        _print_human(status, plan, cost, plans, complete, limit, format_plan)
    raise typer.Exit(_EXIT_OF_STATUS[status])


def _print_human(status: str, plan: tuple[str, ...] | None, cost: int | None,
                 plans: tuple[tuple[str, ...], ...] | None, complete: bool | None, limit: int,
                 format_plan: Any) -> None:
    """IPC plan text on stdout (so it can be redirected into a plan file); verdicts on stderr."""
    if plans is not None:
        for k, p in enumerate(plans, start=1):
            typer.echo(f"; optimal plan {k} of {len(plans)}{'' if complete else '+'}")
            typer.echo(format_plan(p, cost), nl=False)
        if cost is not None:
            cut = "" if complete else (f" (cut at --limit {limit}; there are more)" if status == "solved"
                                       else " (out of time: there may be more)")
            typer.echo(f"{len(plans)} optimal plan(s) of cost {cost}{cut}", err=True)
    elif plan is not None:
        typer.echo(format_plan(plan, cost), nl=False)
    messages = {"unsolvable": "unsolvable: no plan exists (proven)",
                "unsolved": "no plan found; the search was incomplete, so this proves nothing",
                "timeout": "out of time: no plan found within --time-limit",
                "limit": "out of memory or search budget: no plan found"}
    if status in messages and not (status == "timeout" and cost is not None):
        typer.echo(messages[status], err=True)
