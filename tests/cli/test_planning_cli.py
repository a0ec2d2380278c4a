"""`explicable validate` and `explicable plan`: output, JSON keys and exit statuses 0/1/2/3.

Most cases run in-process through typer's CliRunner; the bad-input cases also run the installed
console script in a subprocess, to see the real stderr and make sure no traceback escapes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from ipc_benchmarks import REPO, ipc_instance
from pddl_fixtures import BLOCKS_DOMAIN as DOMAIN
from pddl_fixtures import BLOCKS_PROBLEM as PROBLEM
from typer.testing import CliRunner

from app.cli import cli

runner = CliRunner()

UNSOLVABLE = PROBLEM.replace("(:init (clear a) (clear b))", "(:init (clear a))")


@pytest.fixture
def files(tmp_path: Path):
    def write(domain: str = DOMAIN, problem: str = PROBLEM, plan: str | None = None) -> list[str]:
        (tmp_path / "domain.pddl").write_text(domain)
        (tmp_path / "problem.pddl").write_text(problem)
        paths = [str(tmp_path / "domain.pddl"), str(tmp_path / "problem.pddl")]
        if plan is not None:
            (tmp_path / "plan.txt").write_text(plan)
            paths.append(str(tmp_path / "plan.txt"))
        return paths

    return write


def run(*args: str):
    return runner.invoke(cli, list(args))


def run_script(*args: str) -> subprocess.CompletedProcess[str]:
    """The console script in a fresh process: real stdout/stderr separation and exit status."""
    code = "from app.cli import main; main()"
    return subprocess.run([sys.executable, "-c", code, *args], check=False, capture_output=True, text=True, cwd=REPO,
                          timeout=120)


# ---- validate ---------------------------------------------------------------------------------

def test_validate_a_valid_plan(files) -> None:
    r = run("validate", *files(plan="(move a b)\n"))
    assert r.exit_code == 0
    assert r.stdout.strip() == "Plan valid: 1 step(s), cost 1"


def test_validate_reports_the_first_failing_step_and_atom(files) -> None:
    r = run("validate", *files(plan="(move a b)\n(move b a)\n"))
    assert r.exit_code == 1
    assert "Plan invalid: step 2 (move b a): precondition not satisfied: (clear b)" in r.stdout
    assert "executed 1 of 2 step(s), cost so far 1" in r.stdout


def test_validate_json(files) -> None:
    r = run("validate", *files(plan="(move a b)\n(move b a)\n"), "--json")
    assert r.exit_code == 1
    out = json.loads(r.stdout)
    assert {"valid", "cost", "failed_step", "failed_atoms", "unsatisfied_goals", "message"} <= set(out)
    assert out["valid"] is False and out["failed_step"] == 2 and out["failed_atoms"] == ["(clear b)"]
    assert out["cost"] == 1 and out["unsatisfied_goals"] == []
    r = run("validate", *files(plan="; nothing\n"), "--json")
    out = json.loads(r.stdout)
    assert r.exit_code == 1 and out["failed_step"] is None and out["unsatisfied_goals"] == ["(on a b)"]
    assert out["message"] == "goal not reached: (on a b)" and out["goal_reached"] is False
    r = run("validate", *files(plan="(move a b)\n"), "--json")
    out = json.loads(r.stdout)
    assert r.exit_code == 0 and out["valid"] is True and out["cost"] == 1 and out["goal_reached"] is True


def test_validate_refuses_a_malformed_plan_file_naming_its_line(files) -> None:
    r = run_script("validate", *files(plan="(move a b)\nmove b a\n"))
    assert r.returncode == 2
    assert r.stderr.endswith("plan.txt:2: expected one action such as '(move a b)' per line, found 'move b a'\n")
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


# ---- plan ---------------------------------------------------------------------------------------

def test_plan_prints_an_ipc_plan_that_validates(files, tmp_path: Path) -> None:
    paths = files()
    r = run("plan", *paths)
    assert r.exit_code == 0
    assert r.stdout == "(move a b)\n; cost = 1 (general cost)\n"
    (tmp_path / "out.plan").write_text(r.stdout)
    assert run("validate", *paths, str(tmp_path / "out.plan")).exit_code == 0


@pytest.mark.parametrize("planner", ["builtin", "fast-downward"])
def test_plan_json_on_an_ipc_instance(planner: str) -> None:
    inst = ipc_instance("transport-opt08-strips/p01")
    r = run("plan", str(inst.domain), str(inst.problem), "--planner", planner, "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert {"cost", "plan", "planner", "seconds"} <= set(out)
    assert out["cost"] == 54 and out["planner"] == planner and len(out["plan"]) == 5
    assert all(isinstance(s, str) and not s.startswith("(") for s in out["plan"])
    assert out["seconds"] >= 0 and "plans" not in out


def test_plan_all_optimal_json_and_the_limit() -> None:
    inst = ipc_instance("gripper/prob01")
    args = ["plan", str(inst.domain), str(inst.problem), "--all-optimal", "--json"]
    full = json.loads(run(*args).stdout)
    assert full["complete"] is True and len(full["plans"]) == 384 and full["cost"] == 11
    assert full["plan"] == full["plans"][0] and full["plans"] == sorted(full["plans"])
    r = run(*args, "--limit", "10")
    assert r.exit_code == 0
    cut = json.loads(r.stdout)
    assert cut["complete"] is False and cut["plans"] == full["plans"][:10]


def test_plan_all_optimal_human_output_counts_the_plans(files) -> None:
    r = runner.invoke(cli, ["plan", *files(), "--all-optimal"])
    assert r.exit_code == 0
    assert "; optimal plan 1 of 1\n(move a b)\n" in r.stdout
    assert "1 optimal plan(s) of cost 1" in r.stderr


@pytest.mark.parametrize("planner", ["builtin", "fast-downward"])
def test_plan_exits_1_on_a_proven_unsolvable_problem(files, planner: str) -> None:
    r = run("plan", *files(problem=UNSOLVABLE), "--planner", planner, "--json")
    assert r.exit_code == 1
    out = json.loads(r.stdout)
    assert out["cost"] is None and out["plan"] is None and out["status"] == "unsolvable"


def test_plan_exits_3_when_out_of_time() -> None:
    inst = ipc_instance("woodworking-opt11-strips/p01")  # blind search needs ~40 s
    r = run("plan", str(inst.domain), str(inst.problem), "--heuristic", "blind", "--time-limit", "0.5", "--json")
    assert r.exit_code == 3
    out = json.loads(r.stdout)
    assert out["status"] == "timeout" and out["cost"] is None and out["plan"] is None
    r = run("plan", str(inst.domain), str(inst.problem), "--heuristic", "blind", "--time-limit", "0.5")
    assert r.exit_code == 3 and "out of time" in r.stderr


def test_fast_downward_out_of_time_and_its_search_option() -> None:
    inst = ipc_instance("woodworking-opt11-strips/p01")
    r = run("plan", str(inst.domain), str(inst.problem), "--planner", "fast-downward", "--search", "astar(blind())",
            "--time-limit", "1", "--json")
    assert r.exit_code == 3 and json.loads(r.stdout)["status"] == "timeout"
    r = run("plan", str(inst.domain), str(inst.problem), "--planner", "fast-downward", "--search", "astar(bad())")
    assert r.exit_code == 2 and r.stderr.count("\n") == 1 and "search input error" in r.stderr
    r = run("plan", str(inst.domain), str(inst.problem), "--search", "astar(blind())")
    assert r.exit_code == 2 and "--search is a Fast Downward option" in r.stderr


def test_all_optimal_is_refused_for_fast_downward(files) -> None:
    r = run("plan", *files(), "--planner", "fast-downward", "--all-optimal")
    assert r.exit_code == 2 and "--all-optimal needs --planner builtin" in r.stderr


# ---- bad PDDL: one line file:line:col on stderr, exit 2, never a traceback -------------------------

BROKEN = [
    ("missing parenthesis", DOMAIN[:-2], PROBLEM, "domain.pddl:1:1: missing ')'"),
    ("unknown type", DOMAIN.replace("(?x - block ?y - block)\n", "(?x - blok ?y - block)\n"), PROBLEM,
     "domain.pddl:6:23: unknown type 'blok'"),
    ("undefined predicate", DOMAIN.replace("(clear ?x) (clear ?y)", "(clear ?x) (free ?y)"), PROBLEM,
     "domain.pddl:7:36: undefined predicate 'free' in action 'move'"),
    ("wrong arity", DOMAIN.replace("(and (on ?x ?y)", "(and (on ?x)"), PROBLEM,
     "domain.pddl:8:19: predicate 'on' takes 2 argument(s), got 1 in action 'move'"),
    ("undefined object in problem", DOMAIN, PROBLEM.replace("(clear b))", "(clear c))"),
     "problem.pddl:3:27: undefined object 'c' in :init"),
    ("wrong arity in goal", DOMAIN, PROBLEM.replace("(on a b)", "(on a)"),
     "problem.pddl:4:16: predicate 'on' takes 2 argument(s), got 1 in :goal"),
    ("conditional effect", DOMAIN.replace("(not (clear ?y))", "(when (clear ?x) (clear ?y))"), PROBLEM,
     "domain.pddl:8:29: a conditional effect ('when') is not supported"),
]


@pytest.mark.parametrize(("domain", "problem", "expected"), [pytest.param(*b[1:], id=b[0]) for b in BROKEN])
@pytest.mark.parametrize("command", ["plan", "plan-fd", "validate"])
def test_broken_pddl_gives_one_line_with_its_position_and_exit_2(files, domain, problem, expected,
                                                                 command: str) -> None:
    paths = files(domain, problem, plan="(move a b)\n")
    if command == "validate":
        args = ["validate", *paths]
    else:
        args = ["plan", *paths[:2]] + (["--planner", "fast-downward"] if command == "plan-fd" else [])
    r = run(*args)
    assert r.exit_code == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    path, _, rest = r.stderr.partition(":")
    assert f"{Path(path).name}:{rest}".startswith(expected)


def test_broken_pddl_through_the_console_script(files) -> None:
    r = run_script("plan", *files(domain=DOMAIN.replace("(clear ?x) (clear ?y)", "(clear ?x) (free ?y)")))
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.endswith("domain.pddl:7:36: undefined predicate 'free' in action 'move'\n")
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def test_a_missing_file_is_bad_input_not_a_crash(tmp_path: Path) -> None:
    r = run_script("plan", str(tmp_path / "nope.pddl"), str(tmp_path / "nope2.pddl"))
    assert r.returncode == 2
    assert r.stderr.strip().endswith("nope.pddl:0:0: no such file") and "Traceback" not in r.stderr


CLIQUE_DOMAIN = """(define (domain clique) (:requirements :strips :typing :action-costs)
  (:types place)
  (:predicates (at ?p - place) (home ?p - place) (done))
  (:functions (total-cost) - number)
  (:action move :parameters (?a ?b - place) :precondition (at ?a) :effect (and (not (at ?a)) (at ?b)))
  (:action finish :parameters (?p - place) :precondition (and (at ?p) (home ?p))
    :effect (and (done) (increase (total-cost) 1))))
"""
# Free moves between 8 places: loopless plans wander, and most branches are dead (see
# tests/planner/search_tasks.py `clique`).
CLIQUE_PROBLEM = """(define (problem eight) (:domain clique) (:objects p0 p1 p2 p3 p4 p5 p6 p7 - place)
  (:init (at p1) (home p0)) (:goal (done)) (:metric minimize (total-cost)))
"""


def test_plan_all_optimal_names_the_budget_that_stopped_it(files) -> None:
    paths = files(CLIQUE_DOMAIN, CLIQUE_PROBLEM)
    r = run("plan", *paths, "--all-optimal", "--max-nodes", "300", "--json")
    assert r.exit_code == 3
    out = json.loads(r.stdout)
    assert (out["status"], out["stopped_by"], out["cost"], out["complete"]) == ("limit", "--max-nodes", 1, False)
    assert out["plans"] and all(p[-1] == "finish p0" or "finish p0" in p for p in out["plans"])
    r = run("plan", *paths, "--all-optimal", "--max-nodes", "300")
    assert r.exit_code == 3 and "stopped by --max-nodes: there may be more" in r.stderr
    r = run("plan", *paths, "--max-nodes", "0", "--json")
    assert r.exit_code == 3 and json.loads(r.stdout)["stopped_by"] == "--max-nodes"
    r = run("plan", *paths, "--planner", "fast-downward", "--max-nodes", "5")
    assert r.exit_code == 2 and "built-in planner options" in r.stderr


def test_plan_time_limit_covers_the_whole_command(files) -> None:
    r = run("plan", *files(), "--time-limit", "0", "--json")
    assert r.exit_code == 3
    out = json.loads(r.stdout)
    assert (out["status"], out["stopped_by"], out["plan"]) == ("timeout", "--time-limit", None)
    r = run("plan", *files(), "--all-optimal", "--time-limit", "0", "--json")
    assert r.exit_code == 3 and json.loads(r.stdout)["stopped_by"] == "--time-limit"


CORPUS = REPO.parent / "shared" / "ipc-corpus"
# Where `plan --time-limit 1` once ran past 60 s (issue 13): grounding or LM-cut outran the clock.
LARGE_CORPUS_PAIRS = [
    ("childsnack-sat14-strips/domain.pddl", "childsnack-sat14-strips/child-snack_pfile05.pddl"),
    ("hiking-agl14-strips/domain.pddl", "hiking-agl14-strips/testing-3-4-3.pddl"),
    ("openstacks-agl14-strips/domain_p130_2.pddl", "openstacks-agl14-strips/p130_2.pddl"),
    ("openstacks-sat14-strips/domain_p170_2.pddl", "openstacks-sat14-strips/p170_2.pddl"),
    ("parking-sat11-strips/domain.pddl", "parking-sat11-strips/pfile08-031.pddl"),
    ("transport-sat11-strips/domain.pddl", "transport-sat11-strips/p01.pddl"),
]


@pytest.mark.slow
@pytest.mark.parametrize(("domain", "problem"), LARGE_CORPUS_PAIRS,
                         ids=[d.split("/")[0] for d, _ in LARGE_CORPUS_PAIRS])
def test_plan_time_limit_holds_on_large_corpus_tasks(domain: str, problem: str) -> None:
    """Whichever phase the clock runs out in (grounding, which a backstop interrupts, or the
    search, whose heuristic watches the deadline), the answer is exit 3 naming --time-limit."""
    if not (CORPUS / domain).is_file():
        pytest.skip(f"corpus pair not found under {CORPUS}")
    r = run("plan", str(CORPUS / domain), str(CORPUS / problem), "--time-limit", "1", "--json")
    assert r.exit_code == 3, r.output
    out = json.loads(r.stdout)
    assert (out["status"], out["stopped_by"], out["plan"]) == ("timeout", "--time-limit", None)
