"""`explicable db upgrade|current` (app/cli/db.py) and the database helper every command shares
(app/cli/database.py)."""

from __future__ import annotations

import json

from cli_support import run


def test_db_upgrade_and_current(env: dict[str, str]) -> None:
    code, out, _ = run(env, "db", "current", "--json")
    assert code == 1 and json.loads(out)["up_to_date"] is False
    code, out, _ = run(env, "db", "upgrade", "--json")
    data = json.loads(out)
    assert code == 0 and data["revision"] == data["head"]
    code, out, _ = run(env, "db", "current", "--json")
    assert code == 0 and json.loads(out)["up_to_date"] is True


def test_production_needs_a_secret(env: dict[str, str]) -> None:
    code, _, err = run({**env, "ENVIRONMENT": "production", "SECRET_KEY": ""}, "db", "upgrade")
    assert code == 2 and "SECRET_KEY" in err


def test_every_database_command_reports_an_unmigrated_database_in_one_line(env: dict[str, str],
                                                                           tmp_path) -> None:  # type: ignore[no-untyped-def]
    for args in (("study", "phase", "car", "test"), ("study", "export", "car", "-o", str(tmp_path / "out")),
                 ("study", "aggregate", "car"), ("user", "list")):
        code, out, err = run(env, *args)
        assert code == 2 and out == "", args
        assert len(err.strip().splitlines()) == 1 and "explicable db upgrade" in err, (args, err)


def test_database_errors_never_print_the_password(tmp_path) -> None:  # type: ignore[no-untyped-def]
    env = {"DATABASE_URL": "postgresql+psycopg://someone:hunter2@127.0.0.1:1/none", "ENVIRONMENT": "test",
           "SECRET_KEY": "cli-tests-" + "k" * 40}
    code, _, err = run(env, "study", "phase", "car", "test")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "hunter2" not in err and "127.0.0.1:1" in err
