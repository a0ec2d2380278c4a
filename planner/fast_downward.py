"""Fast Downward (the `up-fast-downward` wheel) as the cost-optimal baseline planner.

It runs as a subprocess (`python <wheel>/downward/fast-downward.py ...`) in a fresh temporary
directory, so concurrent runs never share `output.sas` or plan files, with `--plan-file` and an
overall time limit. Its exit codes are mapped to the statuses of the built-in search (see
`STATUS_OF_EXIT_CODE`, read from the driver's `returncodes` module of Fast Downward 26.x); input
and planner errors are raised as `FastDownwardError` carrying the planner's own diagnostic lines.

The input is first read with the project's parser (`check_input=True`), because Fast Downward's
translator reports faults without positions and silently drops an action whose parameter has an
undefined type: a user gets the same `file:line:col` error from either planner.
"""

from __future__ import annotations

import importlib.util
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from planner.errors import PlanFormatError, PlannerError
from planner.plans import parse_plan

FDStatus = Literal["solved", "unsolvable", "unsolved", "timeout", "limit"]

# Fast Downward's driver/returncodes.py. 1-3: a plan was found before memory/time ran out
# (anytime configurations); 12: an incomplete search gave up, which proves nothing.
STATUS_OF_EXIT_CODE: dict[int, FDStatus] = {
    0: "solved", 1: "solved", 2: "solved", 3: "solved",
    10: "unsolvable", 11: "unsolvable", 12: "unsolved", 13: "unsolvable",
    20: "limit", 21: "timeout", 22: "limit", 23: "timeout", 24: "timeout",
}
ERROR_EXIT_CODES: dict[int, str] = {
    30: "translator critical error", 31: "translator input error",
    32: "search critical error", 33: "search input error", 34: "search unsupported",
    35: "driver critical error", 36: "driver input error", 37: "driver unsupported",
}
DEFAULT_SEARCH = "astar(lmcut())"  # what `--alias seq-opt-lmcut` runs

_EXPANDED = re.compile(r"Expanded (\d+) state\(s\)\.")
_SEARCH_TIME = re.compile(r"Search time: ([0-9.]+)s")
_COST = re.compile(r";\s*cost\s*=\s*(\d+)")
# Driver chatter that says nothing about what went wrong.
_NOISE = re.compile(r"^(INFO|Remove intermediate file|Driver aborting|translate exit code|search exit code"
                    r"|\[t=|Parsing\.\.\.|Normalizing|Instantiating|Computing|Building|Translating"
                    r"|Detecting|Reordering|Writing|Done!|Simplifying|Processing|Checking|Generating)")


class FastDownwardError(PlannerError):
    """Fast Downward refused the input or failed; the message carries its diagnostics."""

    def __init__(self, message: str, exit_code: int | None = None, output: str = "") -> None:
        super().__init__(message)
        self.exit_code = exit_code
        self.output = output


@dataclass(frozen=True)
class FastDownwardResult:
    """One run. `plan`/`cost` are set iff `status == "solved"`; `expanded` and `search_seconds`
    are Fast Downward's own figures (None when it did not print them); `seconds` is wall-clock
    time of the whole subprocess; `stderr` what it wrote there."""

    status: FDStatus
    plan: tuple[str, ...] | None
    cost: int | None
    expanded: int | None
    seconds: float
    stderr: str
    exit_code: int = 0
    search_seconds: float | None = None


def driver_path() -> Path:
    """`fast-downward.py` inside the installed up-fast-downward wheel."""
    spec = importlib.util.find_spec("up_fast_downward")
    if spec is None or not spec.submodule_search_locations:
        raise FastDownwardError("Fast Downward is not installed (the 'up-fast-downward' package is missing)")
    path = Path(next(iter(spec.submodule_search_locations))) / "downward" / "fast-downward.py"
    if not path.is_file():
        raise FastDownwardError(f"the up-fast-downward package has no driver at {path}")
    return path


def solve(domain_path: str | Path, problem_path: str | Path, *, time_limit: float = 60.0,
          search: str = DEFAULT_SEARCH, alias: str | None = None,
          check_input: bool = True) -> FastDownwardResult:
    """Run Fast Downward on a domain and problem file and return its plan and figures.

    `search` is a Fast Downward search string (e.g. "astar(blind())"); `alias` (e.g.
    "seq-opt-lmcut") replaces it when given. `time_limit` bounds the whole run (translator and
    search); the subprocess is killed a little after it if the driver does not stop itself.
    """
    if time_limit <= 0:
        raise PlannerError(f"time limit must be positive, got {time_limit}")
    domain_path, problem_path = Path(domain_path).resolve(), Path(problem_path).resolve()
    if check_input:
        from planner.pddl import load_domain, load_problem

        load_problem(problem_path, load_domain(domain_path))
    limit = max(1, math.ceil(time_limit))
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="explicable-fd-") as tmp:
        plan_file = Path(tmp) / "plan"
        command = [sys.executable, str(driver_path()), "--plan-file", str(plan_file),
                   "--overall-time-limit", f"{limit}s"]
        if alias:
            command += ["--alias", alias, str(domain_path), str(problem_path)]
        else:
            command += [str(domain_path), str(problem_path), "--search", search]
        code, stdout, stderr = _run(command, Path(tmp), timeout=limit + 5.0)
        seconds = time.perf_counter() - started
        if code is None:
            return FastDownwardResult("timeout", None, None, _expanded(stdout), seconds, stderr, -1)
        if code in ERROR_EXIT_CODES:
            detail = _diagnostic(stdout, stderr) or "no diagnostic printed"
            raise FastDownwardError(f"Fast Downward: {ERROR_EXIT_CODES[code]} (exit code {code}): {detail}",
                                    code, stdout + stderr)
        status = STATUS_OF_EXIT_CODE.get(code)
        if status is None and _signal_of(code, stdout) == signal.SIGXCPU:
            status = "timeout"  # the driver's CPU limit killed a component before it could exit 23
        if status is None:
            detail = _diagnostic(stdout, stderr) or "no diagnostic printed"
            raise FastDownwardError(f"Fast Downward ended with unexpected exit code {code}: {detail}",
                                    code, stdout + stderr)
        plan: tuple[str, ...] | None = None
        cost: int | None = None
        if status == "solved":
            found = _last_plan_file(plan_file)
            if found is None:
                raise FastDownwardError(f"Fast Downward reported a plan (exit code {code}) but wrote no plan "
                                        "file", code, stdout + stderr)
            plan, cost = _read_plan(found)
        return FastDownwardResult(status, plan, cost, _expanded(stdout), seconds, stderr, code,
                                  _search_seconds(stdout))


def _run(command: list[str], cwd: Path, timeout: float) -> tuple[int | None, str, str]:
    """Run in its own session, so a kill on timeout takes the translator/search child with it."""
    proc = subprocess.Popen(command, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        stdout, stderr = proc.communicate()
        return None, stdout, stderr
    except BaseException:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
        raise
    return proc.returncode, stdout, stderr


def _signal_of(code: int, stdout: str) -> int | None:
    """The signal that killed a component: the driver passes it on as 256 - signal and prints
    `translate exit code: -N` / `search exit code: -N`."""
    found = re.findall(r"(?:translate|search) exit code: -(\d+)", stdout)
    if found:
        return int(found[-1])
    return 256 - code if 128 < code < 256 else None


def _last_plan_file(plan_file: Path) -> Path | None:
    """`plan`, or for anytime configurations the last of `plan.1`, `plan.2`, ..."""
    if plan_file.is_file():
        return plan_file
    numbered = [p for p in plan_file.parent.glob(plan_file.name + ".*") if p.suffix[1:].isdigit()]
    return max(numbered, key=lambda p: int(p.suffix[1:]), default=None)


def _read_plan(path: Path) -> tuple[tuple[str, ...], int]:
    text = path.read_text(encoding="utf-8")
    try:
        steps = parse_plan(text, "Fast Downward plan")
    except PlanFormatError as exc:
        raise FastDownwardError(f"cannot read Fast Downward's plan file: {exc}") from None
    costs = _COST.findall(text)
    if not costs:
        raise FastDownwardError("Fast Downward's plan file has no '; cost = N' line")
    return tuple(steps), int(costs[-1])


def _expanded(stdout: str) -> int | None:
    found = _EXPANDED.findall(stdout)
    return int(found[-1]) if found else None


def _search_seconds(stdout: str) -> float | None:
    found = _SEARCH_TIME.findall(stdout)
    return float(found[-1]) if found else None


def _diagnostic(stdout: str, stderr: str) -> str:
    """The lines that explain a failure, without the driver's progress chatter."""
    lines = [ln.strip() for ln in (stdout + "\n" + stderr).splitlines()]
    useful = [ln for ln in lines if ln and not _NOISE.match(ln) and ln != "Traceback:"
              and not ln.startswith("->")]
    errors = [ln for ln in useful if re.match(r"(?i)(error|reason|usage error|no feature|unknown|undefined|"
                                              r"could not|cannot|unsupported|critical)", ln)]
    chosen = errors or useful[-3:]
    return "; ".join(dict.fromkeys(chosen))
