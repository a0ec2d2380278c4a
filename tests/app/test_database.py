"""Migrations on SQLite and PostgreSQL, the SQLite pragmas, settings, /healthz, and the
database-level guarantees (unique participant per study id, one slot per assignment)."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError
from sqlalchemy import inspect, text
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session
from webtest_support import import_into, sqlite_settings, tiny_study

from app.config import DEVELOPMENT_SECRET, Settings
from app.db import Database, make_engine
from app.main import create_app
from app.migrate import downgrade, head_revision, migration_status, upgrade
from app.models import Base, Participant, Study, StudyVersion

TABLES = {"studies", "study_versions", "problems", "plans", "plan_slots", "participants", "assignments",
          "labels", "step_shown", "questionnaire_answers"}


def _check_schema(settings: Settings) -> None:
    engine = make_engine(settings)
    try:
        assert migration_status(engine).current is None
        status = upgrade(settings)
        assert status.up_to_date and status.current == head_revision()
        names = set(inspect(engine).get_table_names())
        assert TABLES <= names and "alembic_version" in names
        # The migrations create exactly what the models describe: the columns, and the indexes
        # the queries rely on (a model's index that no migration makes is a slow launch).
        for table in Base.metadata.sorted_tables:
            columns = {c["name"] for c in inspect(engine).get_columns(table.name)}
            assert columns == {c.name for c in table.columns}, table.name
            indexes = {ix["name"] for ix in inspect(engine).get_indexes(table.name)}
            assert {ix.name for ix in table.indexes} <= indexes, table.name
        assert upgrade(settings).up_to_date  # running again is a no-op
    finally:
        engine.dispose()


def test_migrations_on_sqlite(tmp_path: Path) -> None:
    _check_schema(sqlite_settings(tmp_path))


def test_migrations_on_postgresql(pg_url: str) -> None:
    _check_schema(Settings(environment="test", database_url=pg_url, secret_key="s" * 40))


def test_downgrade_and_upgrade_again_on_sqlite(tmp_path: Path) -> None:
    settings = sqlite_settings(tmp_path)
    upgrade(settings)
    assert downgrade(settings, "base").current is None
    engine = make_engine(settings)
    assert not TABLES & set(inspect(engine).get_table_names())
    engine.dispose()
    assert upgrade(settings).up_to_date


def test_sqlite_runs_in_wal_mode_with_foreign_keys(tmp_path: Path) -> None:
    settings = sqlite_settings(tmp_path)
    upgrade(settings)
    engine = make_engine(settings)
    with engine.connect() as conn:
        assert conn.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert conn.execute(text("PRAGMA foreign_keys")).scalar() == 1
    with Session(engine) as s, pytest.raises(IntegrityError):
        s.add(StudyVersion(study_id=12345, number=1, content_hash="x", name="n", description="", instructions="",
                           consent="", threshold=0.7, settings={}, robot_text="", human_text="", mapping_text="",
                           questionnaire_text="", questionnaire=[], source_path=""))
        s.flush()
    engine.dispose()


def test_one_participant_per_study_and_external_id(settings: Settings) -> None:
    import_into(settings, tiny_study())
    engine = make_engine(settings)
    with Session(engine) as s:
        study = s.query(Study).one()
        version = study.versions[0]
        for token in ("a", "b"):
            s.add(Participant(study_id=study.id, study_version_id=version.id, external_id="same",
                              session_token=token, seed=1, phase="train", stage="instructions"))
        with pytest.raises(IntegrityError):
            s.flush()
    engine.dispose()


def test_default_database_is_a_file_under_var(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DATABASE_URL", raising=False)
    settings = Settings(_env_file=None)
    assert settings.database_url == "sqlite:///var/explicable.db"
    assert (settings.host, settings.port) == ("127.0.0.1", 8000)
    make_engine(settings).dispose()
    assert (tmp_path / "var").is_dir()


def test_default_secret_is_refused_outside_development(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("SECRET_KEY", raising=False)
    with pytest.raises(ValidationError, match="SECRET_KEY"):
        Settings(_env_file=None, environment="production")
    with pytest.raises(ValidationError, match="at least 32"):
        Settings(_env_file=None, environment="production", secret_key="short")
    assert Settings(_env_file=None, environment="development").secret_key == DEVELOPMENT_SECRET
    assert Settings(_env_file=None, environment="production", secret_key="k" * 40).secret_key == "k" * 40


def test_settings_come_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DATABASE_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test")
    monkeypatch.setenv("PORT", "8123")
    monkeypatch.setenv("HOST", "0.0.0.0")
    settings = Settings(_env_file=None)
    assert (settings.database_url, settings.port, settings.host, settings.is_sqlite) == (
        "postgresql+psycopg://postgres@127.0.0.1:5432/test", 8123, "0.0.0.0", False)


def test_healthz_reports_the_database(settings: Settings, tmp_path: Path) -> None:
    with TestClient(create_app(settings)) as client:
        r = client.get("/healthz")
        assert r.status_code == 200 and r.json()["database"] == "reachable"
    dead = Settings(environment="test", database_url="postgresql+psycopg://nobody@127.0.0.1:1/none",
                    secret_key="s" * 40)
    with TestClient(create_app(dead)) as client:
        r = client.get("/healthz")
        assert r.status_code == 503 and r.json()["database"] == "unreachable"


def test_a_read_only_request_keeps_the_statements_postgresql_prepared(pg_url: str) -> None:
    """A page that only reads ends its transaction without a ROLLBACK, at which psycopg drops
    every prepared statement of the connection: the participant's short-way writes, sharing
    the pool's connections, were parsed and planned anew after each such page."""
    settings = Settings(environment="test", database_url=pg_url, secret_key="s" * 40, db_threads=1)
    database = Database(settings)  # one thread, one pooled connection: both requests share it

    def read_often(session: Session) -> None:
        for n in range(8):  # psycopg prepares a statement from its fifth run on
            session.execute(text("SELECT :n + 1"), {"n": n})

    def prepared(session: Session) -> int:
        return session.execute(text("SELECT count(*) FROM pg_prepared_statements")).scalar_one()

    try:
        asyncio.run(database.run(read_often))
        assert asyncio.run(database.run(prepared)) >= 1
    finally:
        database.dispose()


def test_a_request_that_fails_still_rolls_back(tmp_path: Path) -> None:
    """Ending a request's reads with COMMIT never commits what a failing request wrote."""
    settings = sqlite_settings(tmp_path)
    upgrade(settings)
    database = Database(settings)

    def write_then_fail(session: Session) -> None:
        session.execute(text("INSERT INTO studies (slug, is_open, current_phase, assignment_seq, created_at) "
                             "VALUES ('lost', 1, 'train', 0, '2026-01-01')"))
        raise RuntimeError("the request failed")

    def slugs(session: Session) -> list[str]:
        return list(session.execute(text("SELECT slug FROM studies")).scalars())

    try:
        with pytest.raises(RuntimeError):
            asyncio.run(database.run(write_then_fail))
        assert asyncio.run(database.run(slugs)) == []
    finally:
        database.dispose()
