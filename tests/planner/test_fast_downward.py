"""Fast Downward as a subprocess: plans and figures read back, exit codes mapped, errors surfaced."""

from __future__ import annotations

import pytest
from ipc_benchmarks import ipc_instance
from search_tasks import write_tiny

from planner.errors import PDDLValidationError, PlannerError
from planner.fast_downward import (
    ERROR_EXIT_CODES,
    STATUS_OF_EXIT_CODE,
    FastDownwardError,
    _diagnostic,
    _last_plan_file,
    _signal_of,
    driver_path,
    solve,
)


def test_the_driver_is_found_in_the_installed_wheel() -> None:
    path = driver_path()
    assert path.name == "fast-downward.py" and path.parent.name == "downward"


def test_a_solved_task_gives_plan_cost_and_expansions() -> None:
    inst = ipc_instance("gripper/prob01")
    r = solve(inst.domain, inst.problem, time_limit=60)
    assert r.status == "solved" and r.exit_code == 0
    assert r.cost == 11 and r.plan is not None and len(r.plan) == 11
    assert r.plan[0].startswith("pick ") and r.plan == tuple(s.lower() for s in r.plan)
    assert r.expanded is not None and r.expanded > 0 and r.search_seconds is not None
    blind = solve(inst.domain, inst.problem, search="astar(blind())")
    assert blind.cost == 11 and blind.expanded > r.expanded  # LM-cut prunes what blind search expands
    alias = solve(inst.domain, inst.problem, alias="seq-opt-lmcut")
    assert alias.cost == 11 and alias.expanded == r.expanded


def test_an_unsolvable_task_is_reported_as_such(tmp_path) -> None:
    domain, problem = write_tiny("locked", tmp_path)
    r = solve(domain, problem)
    assert (r.status, r.plan, r.cost) == ("unsolvable", None, None)
    assert r.exit_code in (10, 11)


def test_running_out_of_time_is_a_timeout_status() -> None:
    inst = ipc_instance("woodworking-opt11-strips/p01")  # blind search needs far more than 1 s
    r = solve(inst.domain, inst.problem, search="astar(blind())", time_limit=1)
    assert (r.status, r.plan, r.cost) == ("timeout", None, None)


def test_a_bad_search_string_surfaces_fast_downward_s_own_message(tmp_path) -> None:
    domain, problem = write_tiny("switches", tmp_path)
    with pytest.raises(FastDownwardError, match=r"search input error \(exit code 33\).*lmcutt") as err:
        solve(domain, problem, search="astar(lmcutt())")
    assert err.value.exit_code == 33 and "\n" not in str(err.value)


def test_broken_pddl_is_caught_with_its_position_before_fast_downward_runs(tmp_path) -> None:
    domain, problem = write_tiny("switches", tmp_path)
    domain.write_text(domain.read_text().replace("(?s - switch) :precondition (not (on ?s)) :effect (on ?s))\n"
                                                 "  (:action push",
                                                 "(?s - swich) :precondition (not (on ?s)) :effect (on ?s))\n"
                                                 "  (:action push"))
    with pytest.raises(PDDLValidationError, match=r"switches-domain.pddl:4:\d+: unknown type 'swich'"):
        solve(domain, problem)
    # Unchecked, Fast Downward's translator would silently drop that action and plan anyway.
    r = solve(domain, problem, check_input=False)
    assert r.status == "solved" and all(s.startswith("push") for s in r.plan or ())


def test_fast_downward_s_translator_errors_are_surfaced_when_unchecked(tmp_path) -> None:
    domain, problem = write_tiny("switches", tmp_path)
    domain.write_text(domain.read_text()[:-3])
    with pytest.raises(FastDownwardError, match=r"translator input error \(exit code 31\).*Could not parse"):
        solve(domain, problem, check_input=False)


def test_a_non_positive_time_limit_is_refused(tmp_path) -> None:
    domain, problem = write_tiny("switches", tmp_path)
    with pytest.raises(PlannerError, match="time limit"):
        solve(domain, problem, time_limit=0)


def test_every_documented_exit_code_is_mapped_once() -> None:
    assert set(STATUS_OF_EXIT_CODE).isdisjoint(ERROR_EXIT_CODES)
    assert set(STATUS_OF_EXIT_CODE) | set(ERROR_EXIT_CODES) == {
        0, 1, 2, 3, 10, 11, 12, 13, 20, 21, 22, 23, 24, *range(30, 38)}
    assert STATUS_OF_EXIT_CODE[12] == "unsolved"  # incomplete search: not a proof
    assert STATUS_OF_EXIT_CODE[23] == STATUS_OF_EXIT_CODE[21] == "timeout"


def test_a_component_killed_by_its_cpu_limit_counts_as_a_timeout() -> None:
    assert _signal_of(232, "translate exit code: -24\n") == 24
    assert _signal_of(247, "") == 9
    assert _signal_of(23, "") is None


def test_anytime_plan_files_are_read_from_the_last_one(tmp_path) -> None:
    base = tmp_path / "plan"
    assert _last_plan_file(base) is None
    for k in (1, 2, 10):
        (tmp_path / f"plan.{k}").write_text("")
    assert _last_plan_file(base) == tmp_path / "plan.10"
    base.write_text("")
    assert _last_plan_file(base) == base


def test_diagnostics_drop_the_driver_chatter() -> None:
    out = "INFO     Running translator.\nParsing...\nError: Could not parse domain file: d.pddl\nReason: Missing ')'\n"
    assert _diagnostic(out, "") == "Error: Could not parse domain file: d.pddl; Reason: Missing ')'"
