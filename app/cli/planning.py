"""`explicable validate` and `explicable plan`: the planning core from the command line.

Exit statuses (shared by every command, see app/cli/errors.py): 0 solved / valid, 1 proven
unsolvable / invalid plan, 2 bad input (one line `file:line:col: message` on stderr), 3 out of
time (or out of another resource). Planner modules are imported inside the commands so that
`explicable --help` and `explicable validate` never import more than they need.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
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
from app.unraisable import dropping_unraisable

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
#: The option of `plan` that sets each budget the library reports in `stopped_by`.
_FLAG_OF_BUDGET = {"time_limit": "--time-limit", "max_expansions": "--max-nodes", "max_nodes": "--max-nodes",
                   "max_memory_mb": "--max-memory"}
#: Seconds past --time-limit before the backstop interrupts a phase that does not watch the clock.
_BACKSTOP_GRACE = 0.2


class _OutOfCommandTime(BaseException):
    """Raised by the SIGALRM backstop; a BaseException so that no `except Exception` swallows it."""


class _Alarm:
    """Whether the backstop fired (it may fire where its exception cannot travel up)."""

    fired = False


@contextmanager
def _backstop(seconds: float) -> Iterator[_Alarm]:
    """Interrupt the block `_BACKSTOP_GRACE` s after `seconds`: grounding does not watch the
    clock (the search does, heuristic evaluations included), nor does numba compiling a kernel
    on a cold cache, and a time limit bounds the whole command. Only where SIGALRM can be used
    (the main thread of a POSIX process); only around work whose result the command drops when
    interrupted (it then reports the timeout and exits).

    The interruption can land inside a ctypes callback of numba's compiler (llvmlite), where
    Python only reports it as "ignored" and the compiler then fails with an error of its own;
    so the alarm records that it fired, and those reports are kept off stderr."""
    alarm = _Alarm()
    if not hasattr(signal, "setitimer") or threading.current_thread() is not threading.main_thread():
        yield alarm
        return

    def expire(signum: int, frame: Any) -> None:
        alarm.fired = True
        raise _OutOfCommandTime

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds + _BACKSTOP_GRACE)
    try:
        with dropping_unraisable(_OutOfCommandTime):
            yield alarm
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _backstop_fired(e: BaseException, alarm: _Alarm | None) -> bool:
    """Whether `e` comes of the backstop's interruption: the interruption itself, a SystemError
    caused by it (inside a numba kernel's object-mode block, where the kernels read the clock),
    or any failure after the alarm fired (numba's compiler, interrupted in a callback)."""
    if isinstance(e, KeyboardInterrupt):
        return False
    return (isinstance(e, _OutOfCommandTime) or (alarm is not None and alarm.fired)
            or (isinstance(e, SystemError) and isinstance(e.__cause__, _OutOfCommandTime)))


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
                                              help="Seconds for the whole command, grounding and "
                                                   "heuristic included, before giving up (exit 3).")] = 60.0,
    max_nodes: Annotated[int | None, typer.Option(
        "--max-nodes", min=0, show_default=False,
        help="Built-in: stop after N search nodes (A* expansions; with --all-optimal also the "
             "optimal-region states and enumeration steps), exit 3. Default: unbounded.")] = None,
    max_memory: Annotated[float | None, typer.Option(
        "--max-memory", min=0.0, show_default=False,
        help="Built-in: stop when the search has grown this process's memory by MB megabytes "
             "(MiB), exit 3. Default: unbounded.", metavar="MB")] = None,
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

    started = time.perf_counter()
    out: dict[str, Any]
    stopped_by: str | None = None
    if planner is PlannerChoice.fast_downward:
        if all_optimal:
            fail("--all-optimal needs --planner builtin: Fast Downward returns one plan", EXIT_BAD_INPUT)
        if max_nodes is not None or max_memory is not None:
            fail("--max-nodes and --max-memory are built-in planner options", EXIT_BAD_INPUT)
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
        from planner.search import all_optimal_plans, optimal_plan

        plans = complete = expanded = plan = cost = None
        alarm: _Alarm | None = None
        try:
            # The whole built-in phase runs under the backstop: grounding does not watch the
            # clock, and neither does numba compiling a kernel on its first call (when the
            # cache is cold: `make install` fills it, see planner/warmup.py).
            with _backstop(max(0.0, time_limit - (time.perf_counter() - started))) as alarm:
                task = load_task(domain, problem)
                left = max(0.0, time_limit - (time.perf_counter() - started))
                if all_optimal:
                    found = all_optimal_plans(task, limit=limit, time_limit=left, max_nodes=max_nodes,
                                              max_memory_mb=max_memory, heuristic=heuristic.value)
                    status, cost, stopped_by = found.status, found.cost, found.stopped_by
                    plans, complete = found.plans, found.complete
                    plan = plans[0] if plans else None
                else:
                    result = optimal_plan(task, time_limit=left, max_expansions=max_nodes,
                                          max_memory_mb=max_memory, heuristic=heuristic.value)
                    status, plan, cost, expanded, stopped_by = (result.status, result.plan, result.cost,
                                                                result.expanded, result.stopped_by)
        except BaseException as e:
            if not _backstop_fired(e, alarm):
                raise
            status, stopped_by = "timeout", "time_limit"
            plan = cost = expanded = None
            if all_optimal:
                plans, complete = (), False
        out = {"status": status, "cost": cost, "plan": list(plan) if plan is not None else None,
               "planner": planner.value, "seconds": round(time.perf_counter() - started, 6)}
        if expanded is not None:
            out["expanded"] = expanded
        out["stopped_by"] = _FLAG_OF_BUDGET.get(stopped_by) if stopped_by else None
    if plans is not None:
        out["plans"] = [list(p) for p in plans]
        out["complete"] = complete
    if json_output:
        print_json(out)
    else:
        flag = _FLAG_OF_BUDGET.get(stopped_by) if stopped_by else None
        _print_human(status, plan, cost, plans, complete, limit, flag, format_plan)
    raise typer.Exit(_EXIT_OF_STATUS[status])


def _print_human(status: str, plan: tuple[str, ...] | None, cost: int | None,
                 plans: tuple[tuple[str, ...], ...] | None, complete: bool | None, limit: int,
                 flag: str | None, format_plan: Any) -> None:
    """IPC plan text on stdout (so it can be redirected into a plan file); verdicts on stderr.
    `flag` is the option whose budget stopped the search, when one did."""
    stopped = f"stopped by {flag}" if flag else ("out of time" if status == "timeout" else "out of memory or budget")
    if plans is not None:
        for k, p in enumerate(plans, start=1):
            typer.echo(f"; optimal plan {k} of {len(plans)}{'' if complete else '+'}")
            typer.echo(format_plan(p, cost), nl=False)
        if cost is not None:
            cut = "" if complete else (f" (cut at --limit {limit}; there are more)" if status == "solved"
                                       else f" ({stopped}: there may be more)")
            typer.echo(f"{len(plans)} optimal plan(s) of cost {cost}{cut}", err=True)
    elif plan is not None:
        typer.echo(format_plan(plan, cost), nl=False)
    messages = {"unsolvable": "unsolvable: no plan exists (proven)",
                "unsolved": "no plan found; the search was incomplete, so this proves nothing",
                "timeout": f"out of time: no plan found within {flag or '--time-limit'}",
                "limit": f"{stopped}: no plan found"}
    if status in messages and not (status in ("timeout", "limit") and cost is not None):
        typer.echo(messages[status], err=True)
