"""The IPC corpus (../shared/ipc-corpus): one domain and problem from every folder of the Fast
Downward benchmark collection, as a researcher bringing their own domain would try them.

Every pair is either in the supported fragment, and then parses, grounds and plans within a
small time limit or stops cleanly at it (the outcome `explicable plan --time-limit S` exits 3
with), or it uses a feature outside it and is refused with `PDDLUnsupportedError` naming that
feature at the file, line and column where it is written. `REFUSED` lists which pairs are which,
so a pair that changes side fails here. `bench/grounding.py` prints the same outcomes as a table,
with our grounding time against Fast Downward's translator.

The planning step runs in a forked child with a hard deadline, so a search that ignored its time
limit fails one test instead of hanging the suite.
"""

from __future__ import annotations

import csv
import functools
import gc
import multiprocessing
import re
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from ipc_benchmarks import REPO

from planner.errors import PDDLUnsupportedError
from planner.grounding import ground
from planner.pddl import load_domain, load_problem, parse_domain, parse_problem
from planner.task import Task

CORPUS_DIR = (REPO / ".." / "shared" / "ipc-corpus").resolve()
CORPUS_MISSING = f"IPC corpus not found at {CORPUS_DIR} (expected ../shared/ipc-corpus beside the repository)"

# A small limit: the property is that it holds (the answer is the exit-3 "timeout" the issue's
# `--time-limit 1` gives), not how far a search gets, and a quarter second checks it as well as
# one second (the heuristic reads the clock every 0.1-1 ms) at a quarter of the suite's time: most
# pairs run to the limit.
PLAN_TIME_LIMIT = 0.25
# What "stops at the limit" allows beyond it: the clock is read between expansions, and the
# machine running the suite may be shared (at 0.5 s + 1.5 s, 16 more pairs overran on a machine
# loaded 8x over its cores).
PLAN_SLACK = 2.0
# Past this the child is killed and the pair fails: the limit did not hold.
HARD_DEADLINE = 20.0

# Folder -> the first unsupported feature, as its keyword; the comment is where it is written.
REFUSED: dict[str, str] = {
    "airport-adl": "exists",  # domain.pddl:46:23
    "assembly": "forall",  # domain.pddl:32:26
    "caldera-opt18-adl": "forall",  # domain.pddl:100:5
    "caldera-sat18-adl": "forall",  # domain.pddl:100:5
    "caldera-split-opt18-adl": "forall",  # domain.pddl:143:9
    "caldera-split-sat18-adl": "forall",  # domain.pddl:143:9
    "cavediving-14-adl": "forall",  # domain.pddl:41:18
    "citycar-opt14-adl": "forall",  # domain.pddl:127:3
    "citycar-sat14-adl": "forall",  # domain.pddl:132:3
    "flashfill-sat18-adl": "forall",  # domain-p01.pddl:3710:9
    "folding-opt23-adl": "or",  # domain.pddl:148:13
    "folding-sat23-adl": "or",  # domain.pddl:148:13
    "maintenance-opt14-adl": "forall",  # domain.pddl:22:6
    "maintenance-sat14-adl": "forall",  # domain.pddl:22:6
    "miconic-fulladl": "imply",  # domain.pddl:49:7
    "miconic-simpleadl": "forall",  # domain.pddl:36:16
    "nurikabe-opt18-adl": "forall",  # domain.pddl:89:9
    "nurikabe-sat18-adl": "forall",  # domain.pddl:89:9
    "openstacks": "forall",  # domain.pddl:30:10
    "openstacks-opt08-adl": "forall",  # domain.pddl:19:10
    "openstacks-sat08-adl": "forall",  # domain.pddl:19:10
    "optical-telegraphs": ":derived",  # domain.pddl:150:1
    "pathways": "or",  # domain_p01.pddl:57:2
    "philosophers": ":derived",  # domain.pddl:150:1
    "psr-large": ":derived",  # domain.pddl:16:3
    "psr-middle": ":derived",  # domain.pddl:16:3
    "recharging-robots-opt23-adl": "or",  # domain.pddl:49:13
    "recharging-robots-sat23-adl": "or",  # domain.pddl:49:13
    "rubiks-cube-opt23-adl": "forall",  # domain.pddl:33:13
    "rubiks-cube-sat23-adl": "forall",  # domain.pddl:33:13
    "schedule": "when",  # domain.pddl:41:4
    "settlers-opt18-adl": "forall",  # domain.pddl:97:9
    "settlers-sat18-adl": "forall",  # domain.pddl:97:9
    "spider-opt18-strips": "when",  # domain.pddl:97:9
    "spider-sat18-strips": "when",  # domain.pddl:97:9
    "trucks": "forall",  # domain.pddl:24:9
}

# Grounded in the bench only: Fast Downward's translator needs over 60 s on it as well, and our
# grounder some 40 s (80,000 actions), past what the default suite should spend on one pair.
BENCH_ONLY = {"labyrinth-sat23-adl"}


@dataclass(frozen=True)
class CorpusPair:
    """One row of pairs.tsv."""

    domain: Path
    problem: Path
    fd_accepted: bool

    @property
    def folder(self) -> str:
        return self.domain.parent.name


def corpus_pairs() -> list[CorpusPair]:
    """Every pair of ../shared/ipc-corpus/pairs.tsv ([] when the corpus is absent)."""
    index = CORPUS_DIR / "pairs.tsv"
    if not index.is_file():
        return []
    with open(index, encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    return [CorpusPair(CORPUS_DIR / r["domain"], CORPUS_DIR / r["problem"], r["fd_translator"] == "accepted")
            for r in rows]


def _params() -> list[object]:
    params = [pytest.param(pair, id=pair.folder) for pair in corpus_pairs()]
    return params or [pytest.param(None, id="no-corpus", marks=pytest.mark.skip(reason=CORPUS_MISSING))]


def test_the_corpus_is_all_there() -> None:
    """147 pairs, every expected refusal among them, so a lost folder cannot pass unnoticed."""
    pairs = corpus_pairs()
    if not pairs:
        pytest.skip(CORPUS_MISSING)
    folders = {p.folder for p in pairs}
    assert len(pairs) == 147
    assert set(REFUSED) <= folders and BENCH_ONLY <= folders


def _plan_in_child(task: Task, conn: multiprocessing.connection.Connection) -> None:
    from planner.search import optimal_plan

    collecting = _GarbageCollections()
    gc.callbacks.append(collecting)
    started = time.perf_counter()
    result = optimal_plan(task, time_limit=PLAN_TIME_LIMIT)
    conn.send((result.status, time.perf_counter() - started, result.cost, collecting.seconds))
    conn.close()


class _GarbageCollections:
    """A `gc.callbacks` entry that adds up the seconds the collector ran, so an overrun can say
    whether the collector, rather than the search, spent them."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._start = 0.0

    def __call__(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._start = time.perf_counter()
        else:
            self.seconds += time.perf_counter() - self._start


@functools.cache
def _warm_up() -> None:
    """Plan a one-action task in this process once, so that the forked children inherit the
    planner's kernels loaded (from numba's cache, which `make install` fills: planner/warmup.py)
    instead of each loading them again inside its time limit."""
    from planner.search import optimal_plan

    d = parse_domain("(define (domain w) (:predicates (p) (q)) (:action a :precondition (p) :effect (q)))", "w")
    optimal_plan(ground(d, parse_problem("(define (problem v) (:domain w) (:init (p)) (:goal (q)))", "v", d)))


def _plan_fault(task: Task) -> str | None:
    """Why the built-in planner's outcome on `task` is not a clean one, or None when it is."""
    _warm_up()
    ctx = multiprocessing.get_context("fork")
    receiver, sender = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_plan_in_child, args=(task, sender), daemon=True)
    started = time.perf_counter()
    # The child inherits the suite's whole heap (a gigabyte and more by the time this file runs
    # after the web and browser tests). A full collection in the child walks all of it, writing
    # to every page it touches, so each page is copied: over a second on this machine, inside
    # the time limit. Frozen objects are left out of the child's collections; the parent's own
    # collections take them back once the child is started.
    gc.freeze()
    try:
        child.start()
    finally:
        gc.unfreeze()
    sender.close()
    try:
        if not receiver.poll(HARD_DEADLINE):
            return (f"planning with a {PLAN_TIME_LIMIT:g} s time limit was still running after "
                    f"{HARD_DEADLINE:g} s: the limit did not hold")
        status, seconds, cost, collecting = receiver.recv()
    except EOFError:
        return f"the planner died (exit code {child.exitcode}) after {time.perf_counter() - started:.1f} s"
    finally:
        child.kill()
        child.join()
    if status not in ("solved", "unsolvable", "timeout") or (cost is not None) != (status == "solved"):
        return f"unexpected outcome {status!r} (cost {cost})"
    if seconds > PLAN_TIME_LIMIT + PLAN_SLACK:
        return (f"{status} after {seconds:.1f} s with a {PLAN_TIME_LIMIT:g} s time limit "
                f"({collecting:.1f} s of it collecting garbage)")
    return None


@pytest.mark.slow
@pytest.mark.parametrize("pair", _params())
def test_a_corpus_pair_is_planned_within_the_limit_or_refused_by_feature(pair: CorpusPair) -> None:
    feature = REFUSED.get(pair.folder)
    if feature is not None:
        with pytest.raises(PDDLUnsupportedError) as err:
            load_problem(pair.problem, load_domain(pair.domain))
        e = err.value
        assert f"('{feature}') is not supported" in e.message, e.message
        assert e.file == str(pair.domain) and e.line > 0 and e.column > 0
        line = pair.domain.read_text(encoding="utf-8").splitlines()[e.line - 1]
        assert re.match(r"\(\s*" + re.escape(feature) + r"\b", line[e.column - 1:], re.IGNORECASE), (
            f"{e} does not point at the '{feature}'")
        return
    domain = load_domain(pair.domain)
    problem = load_problem(pair.problem, domain)
    if pair.folder in BENCH_ONLY:
        pytest.skip("parsed; grounded only by bench/grounding.py (Fast Downward's translator also exceeds 60 s)")
    task = ground(domain, problem)
    assert task.actions or not pair.fd_accepted
    fault = _plan_fault(task)
    assert fault is None, fault
