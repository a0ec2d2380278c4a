"""`explicable study check|import|phase|export` (app/cli/study.py): check's table, JSON keys and exit
statuses; import's versions and all-or-nothing; phase and export against a database."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
from cli_support import CAR, DELIVERY, counts, run
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session
from typer.testing import CliRunner

from app.cli import cli
from app.models import Study

STUDIES = Path(__file__).resolve().parents[2] / "studies"
KEYS = ["problem", "split", "robot_cost", "human_cost", "expected_plans", "optimal_is_expected", "plans_checked"]


@pytest.fixture(scope="module")
def runner() -> CliRunner:
    return CliRunner()


@pytest.fixture(scope="module")
def car_json(runner: CliRunner) -> list[dict[str, object]]:
    result = runner.invoke(cli, ["study", "check", str(STUDIES / "car"), "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_check_json_has_one_object_per_problem_with_the_documented_keys(car_json: list[dict[str, object]]) -> None:
    assert len(car_json) == 29
    for row in car_json:
        assert list(row)[:len(KEYS)] == KEYS
        assert row["split"] in ("train", "test")
        assert isinstance(row["robot_cost"], int) and isinstance(row["human_cost"], int)
        assert isinstance(row["expected_plans"], int) and row["expected_plans"] >= 1
        assert isinstance(row["optimal_is_expected"], bool)
    rows = {r["problem"]: r for r in car_json}
    assert rows["lane-change-left-1"] == {**rows["lane-change-left-1"], "split": "train", "robot_cost": 6,
                                          "human_cost": 9, "optimal_is_expected": False, "plans_checked": 4}
    assert rows["four-way-stop-7"]["optimal_is_expected"] is True
    assert sum(r["plans_checked"] for r in car_json) == len(list((STUDIES / "car" / "plans").glob("*.plan")))


def test_check_prints_a_table(runner: CliRunner) -> None:
    result = runner.invoke(cli, ["study", "check", str(STUDIES / "car")])
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert "answers to q1, q2, q4, q5, q6, q8" in lines[0]
    assert lines[1].split()[:4] == ["problem", "split", "robot", "human"]
    row = next(line for line in lines if line.startswith("four-way-stop-5 "))
    assert row.split()[:6] == ["four-way-stop-5", "test", "7", "4", "1", "no"]
    # How many equal-cost problems the optimal plan misses depends on the planner's tie-breaking;
    # the seven dearer ones it always misses.
    summary = re.fullmatch(r"test problems: optimal robot plan not expected on (\d+) of 13; "
                           r"explicable plan dearer on 7, as cheap on 6", lines[-1])
    assert summary is not None and 7 <= int(summary.group(1)) <= 13
    # The car's q7 "always" (never drive beside a parked emergency vehicle) strands move-over-2.
    assert "answer q7=always alone leaves move-over-2 without any plan" in result.stderr


def test_base_human_option_uses_the_model_as_shipped(runner: CliRunner) -> None:
    result = runner.invoke(cli, ["study", "check", str(STUDIES / "car"), "--json", "--base-human"])
    assert result.exit_code == 0, result.output
    rows = {r["problem"]: r for r in json.loads(result.stdout)}
    # Before the questionnaire the modeller expected the robot's own lane change.
    assert rows["lane-change-left-1"]["optimal_is_expected"] is True
    assert rows["lane-change-left-1"]["human_cost"] == 6


def test_delivery_check(runner: CliRunner) -> None:
    result = runner.invoke(cli, ["study", "check", str(STUDIES / "delivery"), "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)
    assert len(rows) == 21
    assert all(r["optimal_is_expected"] is False for r in rows if r["split"] == "test")


def test_bad_input_is_one_line_and_exit_2(runner: CliRunner, tmp_path: Path) -> None:
    root = tmp_path / "car"
    shutil.copytree(STUDIES / "car", root)
    questionnaire = root / "questionnaire.toml"
    questionnaire.write_text(questionnaire.read_text().replace("(not (hazard ?to ?l))", "(not (hazzard ?to ?l))"))
    result = runner.invoke(cli, ["study", "check", str(root), "--json"])
    assert result.exit_code == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert "questionnaire.toml: q6 (yes)" in lines[0] and "undefined predicate 'hazzard'" in lines[0]
    assert "Traceback" not in result.output


def test_missing_study_folder_is_exit_2(runner: CliRunner, tmp_path: Path) -> None:
    result = runner.invoke(cli, ["study", "check", str(tmp_path / "none")])
    assert result.exit_code == 2
    assert "not a study folder" in result.stderr


def test_study_import_creates_then_leaves_unchanged_then_skips(env: dict[str, str]) -> None:
    run(env, "db", "upgrade")
    code, out, err = run(env, "study", "import", CAR, DELIVERY, "--json")
    assert code == 0, err
    results = json.loads(out)
    assert [(r["slug"], r["status"], r["version"]) for r in results] == [("car", "created", 1), ("delivery", "created", 1)]
    first = counts(env)
    assert first["studies"] == 2 and first["plans"] == results[0]["plans"] + results[1]["plans"]
    code, out, _ = run(env, "study", "import", CAR, "--json")
    assert code == 0 and json.loads(out)[0]["status"] == "unchanged"
    code, out, _ = run(env, "study", "import", "--if-empty", CAR, DELIVERY, "--json")
    assert code == 0 and {r["status"] for r in json.loads(out)} == {"skipped"}
    assert counts(env) == first


def test_changed_package_becomes_a_new_version(env: dict[str, str], car_copy: Path) -> None:
    assert run(env, "study", "import", str(car_copy))[0] == 0
    toml = car_copy / "study.toml"
    toml.write_text(toml.read_text().replace('name = "Autonomous car"', 'name = "Autonomous car (v2)"'))
    code, out, _ = run(env, "study", "import", str(car_copy), "--json")
    assert code == 0 and json.loads(out)[0]["status"] == "updated" and json.loads(out)[0]["version"] == 2
    assert counts(env)["study_versions"] == 2


def test_bad_package_imports_nothing(env: dict[str, str], car_copy: Path, tmp_path: Path) -> None:
    (car_copy / "robot.pddl").write_text("(define (domain car) (:action oops")
    code, out, err = run(env, "study", "import", CAR, str(car_copy))
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "robot.pddl" in err
    assert counts(env)["studies"] == 0
    code, _, err = run(env, "study", "import", str(tmp_path / "missing"))
    assert code == 2 and "not a study folder" in err


def test_import_into_unmigrated_database_is_one_line(env: dict[str, str]) -> None:
    code, _, err = run(env, "study", "import", CAR)
    assert code == 2 and "explicable db upgrade" in err and len(err.strip().splitlines()) == 1


def test_study_phase_switches_new_participants_to_test_plans(env: dict[str, str]) -> None:
    run(env, "db", "upgrade")
    run(env, "study", "import", CAR)
    code, out, _ = run(env, "study", "phase", "car", "test", "--json")
    result = json.loads(out)
    assert code == 0 and (result["slug"], result["phase"], result["offered"]) == ("car", "test", False)
    assert "test phase has no plans" in result["not_offered_reason"]
    # The car study ships no test plans: switching works, and says the study is now not offered.
    code, out, err = run(env, "study", "phase", "car", "test")
    assert code == 0 and "now label the test plans" in out
    assert err.startswith("warning: car is not offered to newcomers: The test phase has no plans")
    engine = create_engine(env["DATABASE_URL"])
    with Session(engine) as s:
        assert s.scalar(select(Study.current_phase)) == "test"
    engine.dispose()
    code, out, err = run(env, "study", "phase", "car", "train")
    assert code == 0 and err == ""
    assert run(env, "study", "phase", "car", "later")[0] == 2
    assert run(env, "study", "phase", "nope", "test")[0] == 2


def test_study_export_writes_every_table_to_a_folder_or_a_zip(env: dict[str, str], tmp_path: Path) -> None:
    run(env, "db", "upgrade")
    run(env, "study", "import", CAR)
    folder = tmp_path / "export"
    code, stdout, _ = run(env, "study", "export", "car", "-o", str(folder), "--json")
    manifest = json.loads(stdout)
    assert code == 0 and manifest["files"]["labels.csv"]["rows"] == 0 and manifest["study"] == "car"
    assert (folder / "labels.csv").read_text().startswith("problem,plan_id,participant,step,action,label,")
    assert (folder / "answers.csv").read_text().startswith("participant,phase,study_version,question,answer")
    assert json.loads((folder / "manifest.json").read_text())["files"] == manifest["files"]
    code, stdout, _ = run(env, "study", "export", "car", "-o", str(tmp_path / "car.zip"), "--phase", "test")
    assert code == 0 and "0 participants" in stdout and (tmp_path / "car.zip").stat().st_size > 0
    assert run(env, "study", "export", "nope", "-o", str(folder))[0] == 2
    assert run(env, "study", "export", "car", "-o", str(folder), "--phase", "later")[0] == 2
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "mine.txt").write_text("keep me")
    code, _, err = run(env, "study", "export", "car", "-o", str(tmp_path / "notes"))
    assert code == 2 and "not an export folder" in err
    (tmp_path / "afile").write_text("")
    code, _, err = run(env, "study", "export", "car", "-o", str(tmp_path / "afile" / "car.zip"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "afile/car.zip: cannot write" in err
