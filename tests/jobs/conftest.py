"""Fixtures for the job machinery: a migrated SQLite database or a throwaway PostgreSQL one,
session factories on them, and worker subprocesses that know the test kind (`sleepy_kind`)."""

from __future__ import annotations

import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy.orm import Session, sessionmaker

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO / "tests" / "app"))

import sleepy_kind  # noqa: E402,F401  (registers "test-sleep")
from jobs_support import factory_for  # noqa: E402
from webtest_support import postgres_available  # noqa: E402

from app.config import Settings  # noqa: E402
from app.migrate import upgrade  # noqa: E402

PG_ADMIN = "host=127.0.0.1 port=5432 user=postgres dbname=test"


@pytest.fixture
def sqlite_settings(tmp_path: Path) -> Settings:
    settings = Settings(environment="test", database_url=f"sqlite:///{tmp_path / 'jobs.db'}",
                        secret_key="test-secret-" + "x" * 40)
    upgrade(settings)
    return settings


@pytest.fixture
def pg_settings() -> Iterator[Settings]:
    if not postgres_available():
        pytest.skip("PostgreSQL not reachable at 127.0.0.1:5432 (user postgres, db test)")
    import psycopg

    name = f"explicable_jobs_{uuid.uuid4().hex[:12]}"
    with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    settings = Settings(environment="test", database_url=f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}",
                        secret_key="test-secret-" + "x" * 40)
    try:
        upgrade(settings)
        yield settings
    finally:
        with psycopg.connect(PG_ADMIN, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture
def factory(sqlite_settings: Settings) -> Iterator[sessionmaker[Session]]:
    yield from factory_for(sqlite_settings)


