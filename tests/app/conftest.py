"""Fixtures for tests/app: every test that takes `settings` (or `engine`, `client`, ...) runs twice,
on a migrated temporary SQLite file and on PostgreSQL.

PostgreSQL: one throwaway database per test run (created, migrated once, dropped at the end);
each test starts from empty tables (TRUNCATE ... RESTART IDENTITY). When the server at
127.0.0.1:5432 does not answer, the PostgreSQL half is skipped with that reason, and the run's
summary says so (tests/conftest.py)."""

from __future__ import annotations

import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine

sys.path.insert(0, str(Path(__file__).resolve().parent))

from webtest_support import (  # noqa: E402
    OnPlan,
    Walker,
    import_into,
    plan_form,
    postgres_available,
    sqlite_settings,
    tiny_study,
)

from app.config import Settings  # noqa: E402
from app.db import make_engine  # noqa: E402
from app.main import create_app  # noqa: E402
from app.migrate import upgrade  # noqa: E402


LOCK_WAIT_MS = 60_000


@pytest.fixture(scope="session")
def pg_run_database() -> Iterator[str]:
    """This run's own PostgreSQL database, migrated to head; dropped when the run ends."""
    if not postgres_available():
        pytest.skip("PostgreSQL not reachable at 127.0.0.1:5432 (user postgres, db test)")
    import psycopg

    name = f"explicable_run_{uuid.uuid4().hex[:12]}"
    with psycopg.connect("host=127.0.0.1 port=5432 user=postgres dbname=test", autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    url = f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
    try:
        upgrade(Settings(environment="test", database_url=url, secret_key="test-secret-" + "x" * 40))
        yield url
    finally:
        with psycopg.connect("host=127.0.0.1 port=5432 user=postgres dbname=test", autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def _empty_tables(url: str) -> None:
    import psycopg

    with psycopg.connect(url.replace("postgresql+psycopg://", "postgresql://"), autocommit=True) as conn:
        conn.execute("SET lock_timeout = '10s'")
        tables = [row[0] for row in conn.execute(
            "SELECT tablename FROM pg_tables WHERE schemaname = 'public' AND tablename <> 'alembic_version'")]
        if tables:
            conn.execute(f"TRUNCATE {', '.join(f'{t!s}' for t in tables)} RESTART IDENTITY CASCADE")


@pytest.fixture(params=["sqlite", "postgresql"])
def settings(request: pytest.FixtureRequest, tmp_path: Path) -> Settings:
    """The platform's settings on a fresh, migrated database: SQLite, then PostgreSQL."""
    # Generous lock waits: these tests check what happens, not how fast, on a shared machine
    # (test_under_load.py shortens them to check the quick 503). Every TestClient comes from one
    # address, so the per-address limit of new participants is off (test_identity.py sets it).
    overrides = {"sqlite_busy_timeout_ms": LOCK_WAIT_MS, "new_participants_per_address": 0}
    if request.param == "sqlite":
        settings = sqlite_settings(tmp_path, **overrides)
        upgrade(settings)
        return settings
    url = request.getfixturevalue("pg_run_database")
    _empty_tables(url)
    return Settings(environment="test", database_url=url, secret_key="test-secret-" + "x" * 40, **overrides)


@pytest.fixture
def pg_url() -> Iterator[str]:
    """A throwaway PostgreSQL database on the local server (created here, dropped after)."""
    if not postgres_available():
        pytest.skip("PostgreSQL not reachable at 127.0.0.1:5432 (user postgres, db test)")
    import psycopg

    name = f"explicable_test_{uuid.uuid4().hex[:12]}"
    with psycopg.connect("host=127.0.0.1 port=5432 user=postgres dbname=test", autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    try:
        yield f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
    finally:
        with psycopg.connect("host=127.0.0.1 port=5432 user=postgres dbname=test", autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture
def engine(settings: Settings) -> Iterator[Engine]:
    engine = make_engine(settings)
    yield engine
    engine.dispose()


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    with TestClient(create_app(settings), follow_redirects=False) as client:
        yield client


@pytest.fixture
def on_first_plan(settings: Settings, client: TestClient) -> OnPlan:
    """A participant of the tiny study (6 plans, k=2, n=3) on their first plan, no step shown yet."""
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    walker = Walker(client, pid="tester")
    page = walker.first_plan()
    return OnPlan(walker, page, *plan_form(page.text))
