"""Built-in optimal search speed against Fast Downward's, on the same IPC instances.

    .venv/bin/python bench/planner.py [--repeats 3] [--heuristics blind,lmcut] [--all] [--json]
                                      [--corpus] [--corpus-seconds 10]

For each instance and heuristic, as medians over `--repeats` runs:
- built-in A* (planner.search): states expanded, search CPU seconds (grounding and the
  heuristic's set-up excluded), expansions per second;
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

`--corpus` adds the large tasks of ../shared/ipc-corpus named in issue 13 (thousands to tens of
thousands of ground actions, not solvable optimally in seconds): both planners search for
`--corpus-seconds` (ours with `time_limit`, Fast Downward with the search's own `max_time`, so it
stops itself and prints its statistics), and the rate is expansions per second of search over
that run. A pair our grounder cannot ground within `--corpus-seconds` is reported and skipped.
Per-instance ratios are printed, then medians per heuristic for the IPC instances, the corpus
tasks and both together.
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
from planner.search import SearchBudget, SearchResult, optimal_plan
from planner.search.astar import astar
from planner.search.heuristics import HEURISTICS
from planner.search.packed import packed_task
from planner.search.successors import SuccessorGenerator

IPC = (ROOT / ".." / "shared" / "ipc").resolve()
CORPUS = (ROOT / ".." / "shared" / "ipc-corpus").resolve()
#: The large corpus pairs on which `explicable plan --time-limit 1` once ran past 60 s (issue 13).
CORPUS_PAIRS = [
    ("childsnack-sat14-strips/domain.pddl", "childsnack-sat14-strips/child-snack_pfile05.pddl"),
    ("hiking-agl14-strips/domain.pddl", "hiking-agl14-strips/testing-3-4-3.pddl"),
    ("openstacks-agl14-strips/domain_p130_2.pddl", "openstacks-agl14-strips/p130_2.pddl"),
    ("openstacks-sat14-strips/domain_p170_2.pddl", "openstacks-sat14-strips/p170_2.pddl"),
    ("parking-sat11-strips/domain.pddl", "parking-sat11-strips/pfile08-031.pddl"),
    ("transport-sat11-strips/domain.pddl", "transport-sat11-strips/p01.pddl"),
]
DEFAULT = ["blocks/probBLOCKS-6-0", "elevators-opt08-strips/p01", "elevators-opt08-strips/p02",
           "gripper/prob03", "parcprinter-opt11-strips/p01", "transport-opt08-strips/p02"]
MIN_FD_SECONDS = 0.001
FD_SEARCH = {"blind": "astar(blind())", "lmcut": "astar(lmcut())", "hmax": "astar(hmax())"}


@dataclass(frozen=True)
class Row:
    instance: str
    group: str  # "ipc" (solved to optimality) or "corpus" (a fixed search time)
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


def warm_up() -> None:
    """Load the compiled kernels once (numba's cache), outside every timed run: Fast Downward's
    figures exclude its start-up too. With a time limit: a process's first clock reading from
    a kernel costs tens of milliseconds."""
    task = _ground(IPC / "gripper" / "domain.pddl", IPC / "gripper" / "prob01.pddl")
    for h in FD_SEARCH:
        optimal_plan(task, heuristic=h, max_expansions=2, time_limit=60.0)


def timed_search(task, heuristic: str, time_limit: float) -> tuple[SearchResult, float]:
    """A* and its CPU seconds, the heuristic's and successor generator's set-ups excluded (as
    Fast Downward's "Search time" excludes its own): on tasks with tens of thousands of
    actions, building them takes a good part of a second, which is not search speed."""
    h = HEURISTICS[heuristic](task)
    gen = SuccessorGenerator(task)
    packed_task(task, gen)  # the compiled blind search's arrays, kept beside the generator
    started = time.process_time()
    result = astar(task, h, SearchBudget(time_limit=time_limit), gen)
    return result, time.process_time() - started


def _ground(domain: Path, problem: Path):
    d = load_domain(domain)
    return ground(d, load_problem(problem, d))


def measure(ident: str, domain: Path, problem: Path, heuristic: str, repeats: int, time_limit: float) -> Row:
    task = _ground(domain, problem)
    ours = []
    cpu: list[float] = []
    for _ in range(repeats):
        result, spent = timed_search(task, heuristic, time_limit)
        ours.append(result)
        cpu.append(spent)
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
    return Row(ident, "ipc", heuristic, ours[0].cost, o_exp, o_sec, o_exp / o_sec if o_sec else 0.0,
               f_exp, f_sec, f_exp / f_sec if f_sec else 0.0)


def ground_within(domain: Path, problem: Path, seconds: float):
    """Ground in a child process, so that a pair our grounder cannot handle in `seconds` is
    skipped instead of stalling the benchmark; None then."""
    import multiprocessing

    with multiprocessing.get_context("fork").Pool(1) as pool:
        job = pool.apply_async(_ground, (domain, problem))
        try:
            return job.get(timeout=seconds)
        except multiprocessing.TimeoutError:
            return None


def corpus_tasks(ground_limit: float) -> list[tuple[str, Path, Path, object]]:
    """The corpus pairs our grounder grounds within `ground_limit` seconds (the others are named
    on stderr: grounding speed is bench/grounding.py's subject, not this benchmark's)."""
    found = []
    for domain_rel, problem_rel in CORPUS_PAIRS:
        domain, problem = CORPUS / domain_rel, CORPUS / problem_rel
        ident = f"{Path(problem_rel).parent.name}/{Path(problem_rel).stem}"
        started = time.perf_counter()
        task = ground_within(domain, problem, ground_limit)
        if task is None:
            print(f"{ident}: not grounded within {ground_limit:g} s; skipped", file=sys.stderr)
            continue
        print(f"{ident}: {len(task.actions)} ground actions, grounded in {time.perf_counter() - started:.1f} s",
              file=sys.stderr)
        found.append((ident, domain, problem, task))
    return found


def measure_corpus(ident: str, domain: Path, problem: Path, task, heuristic: str, repeats: int,
                   seconds: float) -> Row:
    """Expansions per second over `seconds` of search on both sides (see the module docstring)."""
    rates, fd_rates, ours_exp, ours_sec, fd_exp, fd_sec = [], [], [], [], [], []
    cost = None
    for _ in range(repeats):
        r, spent = timed_search(task, heuristic, seconds)
        ours_exp.append(r.expanded)
        ours_sec.append(spent)
        rates.append(r.expanded / spent if spent else 0.0)
        cost = r.cost if r.status == "solved" else cost
        search = FD_SEARCH[heuristic].replace("())", f"(), max_time={seconds:g})")
        fd = solve(domain, problem, search=search, time_limit=seconds * 4 + 60)
        fd_exp.append(fd.expanded or 0)
        fd_sec.append(fd.search_seconds or 0.0)
        fd_rates.append((fd.expanded or 0) / fd.search_seconds if fd.search_seconds else 0.0)
    return Row(ident, "corpus", heuristic, cost, int(statistics.median(ours_exp)), statistics.median(ours_sec),
               statistics.median(rates), int(statistics.median(fd_exp)), statistics.median(fd_sec),
               statistics.median(fd_rates))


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
    groups = sorted({r.group for r in rows})
    for group in [*groups, "all"] if len(groups) > 1 else groups:
        for h in sorted({r.heuristic for r in rows}):
            chosen = [r for r in rows if r.heuristic == h and group in ("all", r.group)]
            ratios = [r.ratio for r in chosen if r.ratio is not None]
            ours = [r.ours_rate for r in chosen]
            fd = [r.fd_rate for r in chosen if r.ratio is not None]
            if ratios:
                print(f"median over {group} instances ({len(ratios)}), {h}: built-in {statistics.median(ours):.0f} "
                      f"expansions/s, Fast Downward {statistics.median(fd):.0f} expansions/s, "
                      f"median ratio {statistics.median(ratios):.1f}x (max {max(ratios):.1f}x)")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--heuristics", default="blind,lmcut", help="comma-separated: blind, lmcut, hmax")
    parser.add_argument("--all", action="store_true", help="every instance of fd_costs.tsv")
    parser.add_argument("--time-limit", type=float, default=300.0)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--corpus", action="store_true", help="also the large corpus tasks of issue 13")
    parser.add_argument("--corpus-seconds", type=float, default=10.0,
                        help="search seconds per run on each corpus task (both planners)")
    parser.add_argument("--ground-limit", type=float, default=120.0,
                        help="skip a corpus pair our grounder does not ground within this many seconds")
    args = parser.parse_args(argv)
    if not (IPC / "fd_costs.tsv").is_file():
        raise SystemExit(f"IPC benchmarks not found at {IPC}")
    heuristics = args.heuristics.split(",")
    warm_up()
    rows = [measure(ident, d, p, h, args.repeats, args.time_limit)
            for ident, d, p in instances(args.all) for h in heuristics]
    if args.corpus:
        if not CORPUS.is_dir():
            raise SystemExit(f"corpus not found at {CORPUS}")
        for ident, d, p, task in corpus_tasks(args.ground_limit):
            rows += [measure_corpus(ident, d, p, task, h, args.repeats, args.corpus_seconds) for h in heuristics]
    if args.json:
        print(json.dumps([{**asdict(r), "ratio": r.ratio} for r in rows], indent=2))
    else:
        print_table(rows)


if __name__ == "__main__":
    main()
