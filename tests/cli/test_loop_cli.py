"""`explicable study retrain|approve-model|generate` and `explicable jobs`, on a SQLite database
holding the car study and simulated training labels: output, JSON and exit statuses. (The
whole loop through these commands runs in tests/jobs/test_loop_http.py.)"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from app.cli import cli
from app.config import Settings
from app.db import make_engine, make_session_factory
from app.migrate import upgrade

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "jobs"))
from loop_support import import_study, insert_labels, simulated_rows  # noqa: E402


@pytest.fixture(scope="module")
def database(tmp_path_factory: pytest.TempPathFactory) -> str:
    url = f"sqlite:///{tmp_path_factory.mktemp('cli') / 'loop.db'}"
    settings = Settings(environment="test", database_url=url, secret_key="test-secret-" + "x" * 40)
    upgrade(settings)
    engine = make_engine(settings)
    factory = make_session_factory(engine)
    import_study(factory)
    insert_labels(factory, "car", simulated_rows(participants=2))
    engine.dispose()
    return url


def _invoke(database: str, *args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args), env={"DATABASE_URL": database}, catch_exceptions=False)
    return result.exit_code, result.stdout, result.stderr


def test_retrain_approve_and_jobs_from_the_command_line(database: str) -> None:
    code, out, err = _invoke(database, "study", "generate", "car")
    assert code == 2 and "no approved model version" in err

    code, out, err = _invoke(database, "study", "retrain", "car", "--algorithm", "nope")
    assert code == 2 and "unknown algorithm 'nope'" in err

    code, out, _ = _invoke(database, "study", "retrain", "car", "--algorithm", "decision_tree", "--json")
    assert code == 0, out
    job = json.loads(out)
    assert job["status"] == "succeeded" and job["result"]["model_version"] == 1
    assert job["result"]["scores"][0]["algorithm"] == "decision_tree"

    code, out, _ = _invoke(database, "study", "approve-model", "car", "1")
    assert code == 0 and "approved" in out

    code, out, err = _invoke(database, "study", "approve-model", "car", "7")
    assert code == 2 and "no model version 7" in err

    code, out, _ = _invoke(database, "jobs", "list", "--json")
    jobs = json.loads(out)
    assert [(j["kind"], j["status"], j["backend"]) for j in jobs] == [
        ("retrain", "succeeded", "foreground")]
    code, _, err = _invoke(database, "jobs", "cancel", str(jobs[0]["id"]))
    assert code == 2 and "already succeeded" in err
