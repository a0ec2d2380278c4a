"""What every `explicable` command shares: exit statuses, bad-input reporting, JSON output.

Bad input (a `PlannerError`: PDDL fault, unreadable plan, malformed mapping, ...) must reach the
user as ONE line on stderr, `file:line:col: message`, with exit status 2 and never a traceback.
Commands either call `fail(exc)` or wrap their body in `with planner_errors():` (or decorate the
command with `@reports_planner_errors`). Only the standard library, typer and `planner.errors`
are imported here, so that any command module can use it without pulling in the web stack.
"""

from __future__ import annotations

import functools
import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, NoReturn, ParamSpec, TypeVar

import typer

from planner.errors import PlannerError

EXIT_OK = 0
EXIT_NEGATIVE = 1  # proven unsolvable, invalid plan: a definite "no"
EXIT_BAD_INPUT = 2
EXIT_TIMEOUT = 3

P = ParamSpec("P")
R = TypeVar("R")


def one_line(text: str) -> str:
    """Collapse a message to one line: a multi-line stderr would break `file:line:col` tooling."""
    return " ".join(text.split())


def warn(message: str) -> None:
    """One `warning: ...` line on stderr: the command goes on."""
    typer.echo("warning: " + one_line(message), err=True)


def fail(exc: PlannerError | str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    """Print `exc` as one line on stderr and exit with `code` (2, bad input, by default)."""
    typer.echo(one_line(str(exc)), err=True)
    raise typer.Exit(code)


@contextmanager
def planner_errors() -> Iterator[None]:
    """Turn any `PlannerError` raised in the block into `fail(exc)`."""
    try:
        yield
    except PlannerError as exc:
        fail(exc)


def reports_planner_errors(command: Callable[P, R]) -> Callable[P, R]:
    """Decorator form of `planner_errors` for a whole typer command (signature is preserved)."""

    @functools.wraps(command)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with planner_errors():
            return command(*args, **kwargs)
        raise AssertionError("unreachable")  # pragma: no cover  (fail() always raises)

    return wrapper


def print_json(data: Any) -> None:
    """The one JSON format of every `--json` output: UTF-8, 2-space indent, stable key order
    as built by the command (not sorted, so the most important keys come first)."""
    sys.stdout.write(json.dumps(data, indent=2, ensure_ascii=False) + "\n")
    sys.stdout.flush()
