"""Parse + ground time against Fast Downward's translator, and the outcome of every corpus pair.

    .venv/bin/python bench/grounding.py [--repeats 3] [--only FOLDER,...] [--plan] [--json]

Over the pairs of ../shared/ipc-corpus/pairs.tsv (one domain and problem from every folder of
the Fast Downward benchmark collection), one row per pair:
- outcome: `grounded` (atoms / actions), or `refused` with the unsupported feature and where
  it is written, or the error that stopped it;
- ours: wall-clock seconds of `load_domain` + `load_problem` + `ground`, median of `--repeats`;
- fd: Fast Downward's translator (the up-fast-downward wheel, `fast-downward.py --translate`)
  on the same pair, its own "Done! [..., X wall-clock]" figure (the translator without the
  driver's and interpreter's start), median of `--repeats`; its CPU clock ticks in 10 ms, too
  coarse for the small pairs, so wall-clock is used on both sides, measured alternately in one
  run so that the load of a shared machine falls on both;
- ratio: ours / fd (below 1: we are faster). The summary gives the median ratio over the pairs
  both ground, with the worst pairs;
- with `--plan`: the built-in planner (A* with LM-cut) with a 1 s limit on the grounded task,
  in a forked child killed at 10 s: solved / unsolvable / timeout, or `overran` when it ended
  more than 1.5 s past the limit or was killed (what `explicable plan --time-limit 1` must turn
  into exit 3).
The translator also writes SAS+ (invariants, mutexes), work our grounding does not do; the
comparison is the one a user feels: time from files to a task the planner can search.
"""

from __future__ import annotations

import argparse
import csv
import json
import multiprocessing
import re
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from planner.errors import PDDLUnsupportedError, PlannerError  # noqa: E402
from planner.fast_downward import driver_path  # noqa: E402
from planner.grounding import ground  # noqa: E402
from planner.pddl import load_domain, load_problem  # noqa: E402
from planner.task import Task  # noqa: E402

CORPUS = (ROOT / ".." / "shared" / "ipc-corpus").resolve()
FD_TIMEOUT = 120.0
PLAN_TIME_LIMIT = 1.0
PLAN_DEADLINE = 10.0
PLAN_SLACK = 1.5
_DONE = re.compile(r"^Done! \[([0-9.]+)s CPU, ([0-9.]+)s wall-clock\]", re.MULTILINE)
_FEATURE = re.compile(r"\('([^']+)'\)")


@dataclass
class Row:
    folder: str
    fd_verdict: str
    outcome: str  # grounded / refused / error
    detail: str
    atoms: int | None = None
    actions: int | None = None
    ours_seconds: float | None = None
    fd_seconds: float | None = None
    plan: str | None = None
    fd_failure: str | None = None

    @property
    def ratio(self) -> float | None:
        if self.ours_seconds is None or not self.fd_seconds:
            return None
        return self.ours_seconds / self.fd_seconds


def pairs(only: set[str] | None) -> list[tuple[str, Path, Path, str]]:
    with open(CORPUS / "pairs.tsv", encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    found = [(Path(r["domain"]).parent.name, CORPUS / r["domain"], CORPUS / r["problem"], r["fd_translator"])
             for r in rows]
    return [p for p in found if only is None or p[0] in only]


def ours_once(domain: Path, problem: Path) -> tuple[float, Task]:
    started = time.perf_counter()
    d = load_domain(domain)
    task = ground(d, load_problem(problem, d))
    return time.perf_counter() - started, task


def fd_once(domain: Path, problem: Path) -> float | str:
    """The translator's own wall-clock seconds, or "timeout" past FD_TIMEOUT, or "failed"."""
    with tempfile.TemporaryDirectory(prefix="explicable-bench-") as tmp:
        try:
            done = subprocess.run([sys.executable, str(driver_path()), "--translate", str(domain), str(problem)],
                                  cwd=tmp, capture_output=True, text=True, timeout=FD_TIMEOUT)
        except subprocess.TimeoutExpired:
            return "timeout"
    found = _DONE.findall(done.stdout)
    return float(found[-1][1]) if done.returncode == 0 and found else "failed"


def _plan_child(task: Task, conn: object) -> None:
    from planner.search import optimal_plan

    started = time.perf_counter()
    result = optimal_plan(task, time_limit=PLAN_TIME_LIMIT)
    seconds = time.perf_counter() - started
    late = f"overran: {result.status}" if seconds > PLAN_TIME_LIMIT + PLAN_SLACK else result.status
    conn.send(f"{late} ({seconds:.1f} s)")  # type: ignore[attr-defined]


def plan_outcome(task: Task) -> str:
    ctx = multiprocessing.get_context("fork")
    receiver, sender = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_plan_child, args=(task, sender), daemon=True)
    started = time.perf_counter()
    child.start()
    sender.close()
    try:
        if not receiver.poll(PLAN_DEADLINE):
            return f"overran (killed at {PLAN_DEADLINE:g} s)"
        return receiver.recv()
    except EOFError:
        return f"died after {time.perf_counter() - started:.1f} s"
    finally:
        child.kill()
        child.join()


def measure(folder: str, domain: Path, problem: Path, verdict: str, repeats: int, plan: bool) -> Row:
    try:
        first, task = ours_once(domain, problem)
    except PDDLUnsupportedError as exc:
        feature = _FEATURE.search(exc.message)
        where = f"{Path(exc.file).name}:{exc.line}:{exc.column}"
        return Row(folder, verdict, "refused", f"{feature.group(1) if feature else exc.message} at {where}")
    except PlannerError as exc:
        return Row(folder, verdict, "error", str(exc))
    ours = [first]
    fd = [fd_once(domain, problem)]
    for _ in range(repeats - 1):
        ours.append(ours_once(domain, problem)[0])
        fd.append(fd_once(domain, problem))
    fd_ok = [s for s in fd if isinstance(s, float)]
    row = Row(folder, verdict, "grounded", "", len(task.atoms), len(task.actions), statistics.median(ours),
              statistics.median(fd_ok) if len(fd_ok) == len(fd) else None,
              fd_failure=next((s for s in fd if isinstance(s, str)), None))
    if plan:
        row.plan = plan_outcome(task)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--only", help="comma-separated corpus folders")
    parser.add_argument("--plan", action="store_true", help="also plan each grounded pair with a 1 s limit")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    only = set(args.only.split(",")) if args.only else None
    rows = []
    for folder, domain, problem, verdict in pairs(only):
        row = measure(folder, domain, problem, verdict, max(1, args.repeats), args.plan)
        rows.append(row)
        if not args.json:
            print(_line(row), flush=True)
    if args.json:
        print(json.dumps([{**asdict(r), "ratio": r.ratio} for r in rows], indent=2))
        return
    _summary(rows)


def _line(r: Row) -> str:
    if r.outcome != "grounded":
        return f"{r.folder:34} {r.outcome:8} {r.detail}"
    fd = f"{r.fd_seconds:8.3f} s" if r.fd_seconds is not None else f"{r.fd_failure} ({FD_TIMEOUT:g} s limit)"
    ratio = f"{r.ratio:6.2f}x" if r.ratio is not None else "      -"
    plan = f"  plan: {r.plan}" if r.plan else ""
    return (f"{r.folder:34} grounded {r.atoms:6} atoms {r.actions:7} actions  ours {r.ours_seconds:8.3f} s"
            f"  fd {fd}  {ratio}{plan}")


def _summary(rows: list[Row]) -> None:
    grounded = [r for r in rows if r.outcome == "grounded"]
    refused = [r for r in rows if r.outcome == "refused"]
    errors = [r for r in rows if r.outcome == "error"]
    print(f"\n{len(rows)} pairs: {len(grounded)} parsed and grounded, {len(refused)} refused "
          f"as unsupported, {len(errors)} errors")
    features: dict[str, int] = {}
    for r in refused:
        name = r.detail.split(" at ")[0]
        features[name] = features.get(name, 0) + 1
    if features:
        print("refused by feature: " + ", ".join(f"{k} {v}" for k, v in sorted(features.items(), key=lambda kv: -kv[1])))
    if any(r.plan for r in grounded):
        kinds: dict[str, list[str]] = {}
        for r in grounded:
            kinds.setdefault((r.plan or "not planned").split(" ")[0], []).append(r.folder)
        for kind, folders in sorted(kinds.items()):
            shown = ", ".join(folders) if kind not in ("solved",) else ""
            print(f"plan {kind}: {len(folders)}{': ' + shown if shown else ''}")
    ratios = sorted((r.ratio, r.folder) for r in grounded if r.ratio is not None)
    if ratios:
        print(f"grounding ratio ours/Fast Downward's translator (wall-clock, {len(ratios)} pairs): "
              f"median {statistics.median(x for x, _ in ratios):.2f}x, "
              f"total {sum(r.ours_seconds for r in grounded if r.ratio is not None):.1f} s vs "
              f"{sum(r.fd_seconds for r in grounded if r.ratio is not None):.1f} s")
        slow = [f"{f} {x:.2f}x" for x, f in ratios if x > 1]
        print(f"pairs where ours is slower: {len(slow)}" + (": " + ", ".join(reversed(slow)) if slow else ""))


if __name__ == "__main__":
    main()
