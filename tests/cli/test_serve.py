"""`explicable db upgrade|current`, `explicable study import`, `explicable serve` (app/cli/serve.py)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session
from typer.testing import CliRunner

from app.cli import cli
from app.models import Plan, PlanSlot, Study, StudyVersion

REPO = Path(__file__).resolve().parents[2]
CAR, DELIVERY = str(REPO / "studies" / "car"), str(REPO / "studies" / "delivery")


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    return {"DATABASE_URL": f"sqlite:///{tmp_path / 'cli.db'}", "ENVIRONMENT": "test",
            "SECRET_KEY": "cli-tests-" + "k" * 40}


@pytest.fixture
def car_copy(env: dict[str, str], tmp_path: Path) -> Path:
    """A migrated database and a copy of the car study package, for a test to edit."""
    assert run(env, "db", "upgrade")[0] == 0
    copy = tmp_path / "car"
    shutil.copytree(CAR, copy)
    return copy


def run(env: dict[str, str], *args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args), env=env)
    return result.exit_code, result.stdout, result.stderr


def counts(env: dict[str, str]) -> dict[str, int]:
    engine = create_engine(env["DATABASE_URL"])
    with Session(engine) as s:
        out = {m.__tablename__: s.scalar(select(func.count()).select_from(m)) or 0
               for m in (Study, StudyVersion, Plan, PlanSlot)}
    engine.dispose()
    return out


def test_db_upgrade_and_current(env: dict[str, str]) -> None:
    code, out, _ = run(env, "db", "current", "--json")
    assert code == 1 and json.loads(out)["up_to_date"] is False
    code, out, _ = run(env, "db", "upgrade", "--json")
    data = json.loads(out)
    assert code == 0 and data["revision"] == data["head"]
    code, out, _ = run(env, "db", "current", "--json")
    assert code == 0 and json.loads(out)["up_to_date"] is True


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


def test_serve_refuses_an_unmigrated_database(env: dict[str, str]) -> None:
    code, _, err = run(env, "serve", "--port", "1")
    assert code == 2 and "explicable db upgrade" in err


def test_production_needs_a_secret(env: dict[str, str]) -> None:
    code, _, err = run({**env, "ENVIRONMENT": "production", "SECRET_KEY": ""}, "db", "upgrade")
    assert code == 2 and "SECRET_KEY" in err


def test_cli_import_does_not_load_the_web_stack() -> None:
    probe = ("import sys, app.cli; heavy = [m for m in ('fastapi', 'sqlalchemy', 'alembic', 'uvicorn') "
             "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=REPO, check=True)
    assert out.stdout.strip() == "[]"


def test_study_phase_switches_new_participants_to_test_plans(env: dict[str, str]) -> None:
    run(env, "db", "upgrade")
    run(env, "study", "import", CAR)
    code, out, _ = run(env, "study", "phase", "car", "test", "--json")
    assert code == 0 and json.loads(out) == {"slug": "car", "phase": "test"}
    engine = create_engine(env["DATABASE_URL"])
    with Session(engine) as s:
        assert s.scalar(select(Study.current_phase)) == "test"
    engine.dispose()
    assert run(env, "study", "phase", "car", "later")[0] == 2
    assert run(env, "study", "phase", "nope", "test")[0] == 2


def test_study_export_writes_labels_and_answers(env: dict[str, str], tmp_path: Path) -> None:
    run(env, "db", "upgrade")
    run(env, "study", "import", CAR)
    out, answers = tmp_path / "LABELS.csv", tmp_path / "ANSWERS.csv"
    code, stdout, _ = run(env, "study", "export", "car", "-o", str(out), "--answers", str(answers), "--json")
    assert code == 0 and json.loads(stdout)["label_rows"] == 0
    assert out.read_text().startswith("problem,plan_id,participant,step,action,label,")
    assert answers.read_text().startswith("participant,question,answer")
    assert run(env, "study", "export", "nope", "-o", str(out))[0] == 2
