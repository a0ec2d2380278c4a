"""`explicable distance` (app/cli/distance.py): values, JSON keys, mapping, exit statuses."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from pddl_fixtures import LANE_HUMAN as HUMAN
from pddl_fixtures import LANE_MAPPING_TOML
from pddl_fixtures import LANE_PROBLEM as PROBLEM
from pddl_fixtures import LANE_ROBOT as ROBOT
from pddl_fixtures import LANE_WAIT_PROBLEM as WAIT_PROBLEM
from typer.testing import CliRunner

from app.cli import cli


@pytest.fixture()
def files(tmp_path: Path) -> dict[str, Path]:
    paths = {name: tmp_path / name for name in
             ("robot.pddl", "human.pddl", "p1.pddl", "p2.pddl", "late.plan", "wait.plan", "mapping.toml")}
    paths["robot.pddl"].write_text(ROBOT)
    paths["human.pddl"].write_text(HUMAN)
    paths["p1.pddl"].write_text(PROBLEM)
    paths["p2.pddl"].write_text(WAIT_PROBLEM)
    paths["late.plan"].write_text("(move c0 c1)\n(move c1 c2)\n(lighton)\n; cost = 3 (unit cost)\n")
    paths["wait.plan"].write_text("(lighton)\n(move c0 c1)\n(wait2 c1)\n")
    paths["mapping.toml"].write_text(LANE_MAPPING_TOML)
    return paths


def run(files, *extra: str, problem="p1.pddl", plan="late.plan", human="human.pddl"):
    result = CliRunner().invoke(cli, ["distance", "--robot", str(files["robot.pddl"]),
                                      "--human", str(files.get(human, human)),
                                      "--problem", str(files[problem]),
                                      "--plan", str(files.get(plan, plan)), *extra])
    return result.exit_code, result.stdout, result.stderr


def test_json_has_the_documented_keys_and_hand_computed_values(files):
    code, out, _ = run(files, "--json")
    assert code == 0
    data = json.loads(out)
    for key in ("action", "causal_link", "state_sequence", "composite", "expected_plan", "expected_plans",
                "expected_complete"):
        assert key in data
    # test_distances: light last vs E(P_H) = {(lighton, m01, m12)}: dA 0, dC 1 - 6/8, dS 2/3.
    assert data["action"] == 0
    assert data["causal_link"] == pytest.approx(0.25)
    assert data["state_sequence"] == pytest.approx(2 / 3)
    assert data["composite"] == pytest.approx(0.25 + 2 / 3)
    assert data["expected_plan"] == ["lighton", "move c0 c1", "move c1 c2"]
    assert data["expected_plans"] == 1 and data["expected_complete"] is True


def test_text_output(files):
    code, out, _ = run(files)
    assert code == 0
    lines = out.splitlines()
    assert lines[:4] == ["dA 0.000000", "dC 0.250000", "dS 0.666667", "composite 0.916667"]
    assert "#1 of 1 in E(P_H)" in lines[4]
    assert lines[5:] == ["  (lighton)", "  (move c0 c1)", "  (move c1 c2)"]


def test_mapping_file_and_limit(files):
    # lane-2 in M_H: (lighton, m01, wait c1), (lighton, wait c0, m01), (wait c0, lighton, m01):
    # three optimal plans. The robot's (lighton, m01, wait2 c1) maps onto the first exactly in
    # actions and states. Links: 7 each, 6 shared; the robot's wait2 consumes the light
    # (lighton,(light),wait), M_H's move does (lighton,(light),m01): dC = 1 - 6/8.
    code, out, _ = run(files, "--json", "--mapping", str(files["mapping.toml"]), problem="p2.pddl",
                       plan="wait.plan")
    assert code == 0, out
    data = json.loads(out)
    assert data["expected_plans"] == 3 and data["expected_complete"] is True
    assert data["expected_plan"] == ["lighton", "move c0 c1", "wait c1"]
    assert (data["action"], data["state_sequence"]) == (0, 0)
    assert data["causal_link"] == pytest.approx(1 - 6 / 8)
    # Without the mapping, wait2 c1 is unknown to M_H's vocabulary: dA = 1 - 2/4.
    code, out, _ = run(files, "--json", problem="p2.pddl", plan="wait.plan")
    assert json.loads(out)["action"] == 0.5
    code, out, _ = run(files, "--json", "--limit", "1", "--mapping", str(files["mapping.toml"]),
                       problem="p2.pddl", plan="wait.plan")
    data = json.loads(out)
    assert data["expected_plans"] == 1 and data["expected_complete"] is False


def test_literal_adjacent_links_option(files):
    code, out, _ = run(files, "--json", "--links", "adjacent")
    assert code == 0 and json.loads(out)["causal_link"] == pytest.approx(0.5)
    code, _, err = run(files, "--links", "paper")
    assert code == 2 and "--links" in err


@pytest.mark.parametrize("plan_text, message", [
    ("(move c1 c2)\n", r"bad.plan: not executable in domain 'lane-r': step 1 \(move c1 c2\)"),
    ("(move c0 c1)\n", r"bad.plan: the plan does not reach the goal"),
    ("move c0 c1\n", r"bad.plan:1: expected one action"),
])
def test_bad_plans_are_one_line_errors_with_status_2(files, tmp_path, plan_text, message):
    (tmp_path / "bad.plan").write_text(plan_text)
    code, out, err = run(files, plan=str(tmp_path / "bad.plan"))
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert re.search(message, err), err


def test_broken_pddl_names_file_line_and_column(files, tmp_path):
    (tmp_path / "broken.pddl").write_text(HUMAN.replace("(light)))", "(lite)))", 1))
    code, _, err = run(files, human=str(tmp_path / "broken.pddl"))
    assert code == 2
    assert err.startswith(f"{tmp_path / 'broken.pddl'}:") and "lite" in err


def test_unsolvable_human_model_is_a_negative_answer(files, tmp_path):
    (tmp_path / "stuck.pddl").write_text(HUMAN.replace("(and (not (light)))", "(and (light))"))
    code, _, err = run(files, human=str(tmp_path / "stuck.pddl"))
    assert code == 1 and "no plan" in err


def test_out_of_time_is_status_3_and_a_bad_mapping_status_2(files, tmp_path):
    code, out, err = run(files, "--time-limit", "0")
    assert code == 3 and out == "" and "out of time" in err
    (tmp_path / "bad.toml").write_text('[actions]\nwait = "nosuchrobotaction"\n')
    code, _, err = run(files, "--mapping", str(tmp_path / "bad.toml"))
    assert code == 2 and "robot action 'nosuchrobotaction'" in err


def test_a_mapping_entry_for_an_action_this_human_model_lacks_is_a_warning(files, tmp_path):
    """A study's mapping covers every M_H its questionnaire can produce; the base M_H lacks some."""
    (tmp_path / "later.toml").write_text('[actions]\nnope = "wait1"\n')
    code, out, err = run(files, "--mapping", str(tmp_path / "later.toml"))
    assert code == 0 and out
    assert "warning:" in err and "'nope' does not apply" in err
