"""The shared CLI helpers: bad input becomes one stderr line and exit 2; JSON output is stable."""

from __future__ import annotations

import json

import typer
from typer.testing import CliRunner

from app.cli.errors import (
    EXIT_BAD_INPUT,
    fail,
    one_line,
    print_json,
    reports_planner_errors,
)
from planner.errors import PDDLParseError, PlanFormatError

app = typer.Typer()


@app.command()
@reports_planner_errors
def probe(kind: str, count: int = typer.Option(1, "--count")) -> None:
    """A command that fails in the ways real commands do."""
    if kind == "pddl":
        raise PDDLParseError("unexpected ')'\n  with no matching '('", "d.pddl", 3, 14)
    if kind == "plan":
        raise PlanFormatError("empty action '()'", "p.plan", 2)
    if kind == "text":
        fail("--all-optimal needs --planner builtin")
    if kind == "crash":
        raise RuntimeError("a bug, not bad input")
    print_json({"kind": kind, "count": count, "ünï": [1, None]})


def test_a_planner_error_is_one_line_on_stderr_with_exit_2() -> None:
    r = CliRunner().invoke(app, ["pddl"])
    assert r.exit_code == EXIT_BAD_INPUT == 2
    assert r.stderr == "d.pddl:3:14: unexpected ')' with no matching '('\n" and r.stdout == ""
    r = CliRunner().invoke(app, ["plan"])
    assert (r.exit_code, r.stderr) == (2, "p.plan:2: empty action '()'\n")
    r = CliRunner().invoke(app, ["text"])
    assert (r.exit_code, r.stderr) == (2, "--all-optimal needs --planner builtin\n")


def test_the_decorator_keeps_the_command_signature_and_lets_bugs_through() -> None:
    r = CliRunner().invoke(app, ["ok", "--count", "3"])
    assert r.exit_code == 0
    assert json.loads(r.stdout) == {"kind": "ok", "count": 3, "ünï": [1, None]}
    assert "ünï" in r.stdout  # UTF-8, not \\u escapes
    r = CliRunner().invoke(app, ["crash"])
    assert isinstance(r.exception, RuntimeError)  # only PlannerError is "bad input"


def test_one_line_collapses_whitespace() -> None:
    assert one_line("a\n  b\tc \n") == "a b c"


def test_usage_mistakes_are_one_line_with_exit_status_2() -> None:
    """The console script, not CliRunner: click's framed usage box becomes one line."""
    import subprocess
    import sys

    script = "import sys; from app.cli import main; sys.argv[0] = 'explicable'; main()"
    for argv, needle in [(["plan"], "Missing argument"),
                         (["plan", "--limit", "-1", "d", "p"], "--limit"),
                         (["nosuch"], "No such command")]:
        proc = subprocess.run([sys.executable, "-c", script, *argv], capture_output=True, text=True)
        assert proc.returncode == 2, proc.stderr
        assert proc.stdout == ""
        assert len(proc.stderr.strip().splitlines()) == 1 and needle in proc.stderr
        assert "Traceback" not in proc.stderr
