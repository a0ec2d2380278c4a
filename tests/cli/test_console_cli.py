"""`explicable user create|list|disable`, `study aggregate [--approve]`, and `features
--human-version N --phase P` reading what the platform stored."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import sys
from pathlib import Path

import pytest
from cli_support import run

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "app"))

from admin_support import car_database, car_package  # noqa: E402



def test_user_create_list_disable(env: dict[str, str]) -> None:
    assert run(env, "db", "upgrade")[0] == 0
    code, out, _ = run(env, "user", "list")
    assert code == 0 and "explicable user create EMAIL --role admin" in out
    result = run_stdin(env, "a long enough password\n", "user", "create", "Boss@Example.org", "--role", "admin",
                       "--password-stdin", "--json")
    assert result[0] == 0 and json.loads(result[1]) == {"email": "boss@example.org", "role": "admin", "active": True}
    assert run_stdin(env, "short\n", "user", "create", "r@example.org", "--role", "researcher",
                     "--password-stdin")[0] == 2
    again = run_stdin(env, "a long enough password\n", "user", "create", "boss@example.org", "--role", "admin",
                      "--password-stdin")
    assert again[0] == 2 and "exists already" in again[2]
    assert run(env, "user", "create", "x@example.org", "--role", "owner", "--password-stdin")[0] == 2
    listed = json.loads(run(env, "user", "list", "--json")[1])
    assert [(u["email"], u["role"], u["active"]) for u in listed] == [("boss@example.org", "admin", True)]
    code, out, _ = run(env, "user", "disable", "boss@example.org")
    assert code == 0 and "disabled" in out
    assert json.loads(run(env, "user", "list", "--json")[1])[0]["active"] is False
    assert run(env, "user", "disable", "nobody@example.org")[0] == 2


def run_stdin(env: dict[str, str], stdin: str, *args: str) -> tuple[int, str, str]:
    from typer.testing import CliRunner

    from app.cli import cli

    result = CliRunner().invoke(cli, list(args), env=env, input=stdin)
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture
def answered(env: dict[str, str], tmp_path: Path) -> Path:
    """A car study (one plan per participant, its folder returned) whose twenty participants
    answered as Table 1."""
    assert run(env, "db", "upgrade")[0] == 0
    car_package(tmp_path, plans_per_participant=1)
    car_database(env["DATABASE_URL"], answered=True)
    return tmp_path / "car"


def test_study_aggregate_shows_table_1_and_approve_stores_a_version(env: dict[str, str], answered: Path) -> None:
    code, out, _ = run(env, "study", "aggregate", "car")
    assert code == 0 and "kept q1, q2, q4, q5, q6, q8; dropped q3, q7" in out
    assert "q8   extra-safe 5 (25%), turn-taking 15 (75%)" in out and "not stored" in out
    assert "+ action waitatstopsign" in out
    code, out, _ = run(env, "study", "aggregate", "car", "--approve", "--json")
    result = json.loads(out)
    assert code == 0 and result["approved_version"] == 1 and result["kept"] == ["q1", "q2", "q4", "q5", "q6", "q8"]
    assert result["tallies"]["q3"] == {"yes": 9, "no": 11}
    code, _, err = run(env, "study", "aggregate", "car", "--approve")
    assert code == 2 and "identical to human-model version 1" in err
    assert run(env, "study", "aggregate", "nope")[0] == 2


def test_features_reads_a_human_version_and_refuses_mixed_phases(env: dict[str, str], answered: Path,
                                                                 tmp_path: Path) -> None:
    run(env, "study", "aggregate", "car", "--approve")
    export = tmp_path / "export"
    assert run(env, "study", "export", "car", "-o", str(export))[0] == 0
    labels = export / "labels.csv"
    code, out, err = run(env, "features", str(answered), str(labels), "-o", str(tmp_path / "F.csv"),
                         "--human-version", "1", "--json")
    assert code == 0, err
    summary = json.loads(out)
    pddl = (export / "human-models" / "human-model-v1.pddl").read_text()
    assert summary["human_version"] == 1 and summary["rows"] == 20
    assert summary["human_model_hash"] == hashlib.sha256(pddl.encode()).hexdigest()
    assert run(env, "features", str(answered), str(labels), "-o", str(tmp_path / "F.csv"),
               "--human-version", "2")[0] == 2
    # The same labels claimed for the test phase too: refused unless --phase says which.
    rows = list(csv.DictReader(io.StringIO(labels.read_text())))
    mixed = tmp_path / "mixed.csv"
    with mixed.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        first = rows[0]["participant"]
        writer.writerows(r if r["participant"] == first else r | {"phase": "test"} for r in rows)
    code, _, err = run(env, "features", str(answered), str(mixed), "-o", str(tmp_path / "M.csv"))
    assert code == 2 and "holds labels of the test and train phases; choose one with --phase" in err
    code, out, err = run(env, "features", str(answered), str(mixed), "-o", str(tmp_path / "M.csv"), "--phase",
                         "train", "--json")
    assert code == 0 and json.loads(out)["rows"] == 1, err


def test_serve_says_how_to_create_the_first_admin_until_there_is_one(env: dict[str, str],
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    import uvicorn

    monkeypatch.setattr(uvicorn, "run", lambda *args, **kwargs: None)  # serve up to the point of listening
    assert run(env, "db", "upgrade")[0] == 0
    code, _, err = run(env, "serve", "--port", "8123")
    assert code == 0 and "explicable user create EMAIL --role admin" in err and "/admin" in err
    run_stdin(env, "a long enough password\n", "user", "create", "boss@example.org", "--role", "admin",
              "--password-stdin")
    code, _, err = run(env, "serve", "--port", "8123")
    assert code == 0 and "user create" not in err
