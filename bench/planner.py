"""Built-in optimal search speed against Fast Downward's, on the same IPC instances.

    .venv/bin/python bench/planner.py [--repeats 3] [--heuristics blind,lmcut] [--all] [--json]

For each instance and heuristic, as medians over `--repeats` runs:
- built-in A* (planner.search): states expanded, search CPU seconds (grounding excluded),
  expansions per second;
- Fast Downward (the up-fast-downward wheel) with `astar(blind())` / `astar(lmcut())`: its own
  "Expanded N state(s)" and "Search time" (CPU time, as Fast Downward's timer measures it;
  translation excluded, as grounding is for ours). CPU time on both sides keeps the ratio fair
  on a machine shared with other work;
- the ratio of Fast Downward's expansions per second to ours (how many times faster C++ is).
The two searches expand different numbers of states (tie-breaking, Fast Downward's SAS+
encoding and its LM-cut implementation differ), so the rate is the comparable figure; both
expansion counts are printed. Instances: those where blind search expands enough states for a
rate to mean something (`--all` adds the rest, including woodworking whose blind search
takes the built-in planner about 40 s).
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# This file is named planner.py: put the repository first so `planner` is the package, not us.
sys.path.insert(0, str(ROOT))

from planner.fast_downward import solve
from planner.grounding import ground
from planner.pddl import load_domain, load_problem
from planner.search import optimal_plan

IPC = (ROOT / ".." / "shared" / "ipc").resolve()
DEFAULT = ["blocks/probBLOCKS-6-0", "elevators-opt08-strips/p01", "elevators-opt08-strips/p02",
           "gripper/prob03", "parcprinter-opt11-strips/p01", "transport-opt08-strips/p02"]
MIN_FD_SECONDS = 0.001
FD_SEARCH = {"blind": "astar(blind())", "lmcut": "astar(lmcut())", "hmax": "astar(hmax())"}


@dataclass(frozen=True)
class Row:
    instance: str
    heuristic: str
    cost: int | None
    ours_expanded: int
    ours_seconds: float
    ours_rate: float
    fd_expanded: int
    fd_seconds: float
    fd_rate: float

    @property
    def ratio(self) -> float | None:
        if self.fd_seconds < MIN_FD_SECONDS or not self.ours_rate:
            return None
        return self.fd_rate / self.ours_rate


def instances(include_all: bool) -> list[tuple[str, Path, Path]]:
    with open(IPC / "fd_costs.tsv", encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    found = []
    for r in rows:
        ident = f"{Path(r['problem']).parent.name}/{Path(r['problem']).stem}"
        if include_all or ident in DEFAULT:
            found.append((ident, IPC / r["domain"], IPC / r["problem"]))
    return found


def measure(ident: str, domain: Path, problem: Path, heuristic: str, repeats: int, time_limit: float) -> Row:
    d = load_domain(domain)
    task = ground(d, load_problem(problem, d))
    ours = []
    cpu: list[float] = []
    for _ in range(repeats):
        started = time.process_time()
        ours.append(optimal_plan(task, heuristic=heuristic, time_limit=time_limit))
        cpu.append(time.process_time() - started)
    fd = [solve(domain, problem, search=FD_SEARCH[heuristic], time_limit=time_limit) for _ in range(repeats)]
    for r in ours + fd:
        if r.status != "solved":
            raise SystemExit(f"{ident} ({heuristic}): a planner ended with status {r.status}; raise --time-limit")
    if {r.cost for r in ours} != {r.cost for r in fd}:
        raise SystemExit(f"{ident} ({heuristic}): the planners disagree on the optimal cost")
    o_exp = ours[0].expanded
    o_sec = statistics.median(cpu)
    f_exp = fd[0].expanded or 0
    f_sec = statistics.median(r.search_seconds or 0.0 for r in fd)
    return Row(ident, heuristic, ours[0].cost, o_exp, o_sec, o_exp / o_sec if o_sec else 0.0,
               f_exp, f_sec, f_exp / f_sec if f_sec else 0.0)


def print_table(rows: list[Row]) -> None:
    head = (f"{'instance':<32} {'h':<6} {'cost':>7} | {'built-in exp':>12} {'s':>8} {'exp/s':>9} | "
            f"{'FD exp':>9} {'FD s':>8} {'FD exp/s':>10} | {'FD/ours':>7}")
    print(head)
    print("-" * len(head))
    for r in rows:
        fd_rate = "-" if r.fd_seconds < MIN_FD_SECONDS else f"{r.fd_rate:.0f}"
        print(f"{r.instance:<32} {r.heuristic:<6} {r.cost!s:>7} | {r.ours_expanded:>12} {r.ours_seconds:>8.3f} "
              f"{r.ours_rate:>9.0f} | {r.fd_expanded:>9} {r.fd_seconds:>8.4f} {fd_rate:>10} | "
              f"{'-' if r.ratio is None else f'{r.ratio:.1f}':>7}")
    for h in sorted({r.heuristic for r in rows}):
        ratios = [r.ratio for r in rows if r.heuristic == h and r.ratio is not None]
        ours = [r.ours_rate for r in rows if r.heuristic == h]
        fd = [r.fd_rate for r in rows if r.heuristic == h and r.ratio is not None]
        if ratios:
            print(f"median over instances, {h}: built-in {statistics.median(ours):.0f} expansions/s, "
                  f"Fast Downward {statistics.median(fd):.0f} expansions/s, "
                  f"median ratio {statistics.median(ratios):.1f}x")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--heuristics", default="blind,lmcut", help="comma-separated: blind, lmcut, hmax")
    parser.add_argument("--all", action="store_true", help="every instance of fd_costs.tsv")
    parser.add_argument("--time-limit", type=float, default=300.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if not (IPC / "fd_costs.tsv").is_file():
        raise SystemExit(f"IPC benchmarks not found at {IPC}")
    rows = [measure(ident, d, p, h, args.repeats, args.time_limit)
            for ident, d, p in instances(args.all) for h in args.heuristics.split(",")]
    if args.json:
        print(json.dumps([{**asdict(r), "ratio": r.ratio} for r in rows], indent=2))
    else:
        print_table(rows)


if __name__ == "__main__":
    main()
