"""Fixtures for tests/app: a migrated temporary SQLite database, a throwaway PostgreSQL
database, an engine on it, a TestClient of the app on it, and a participant on their first plan."""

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


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    settings = sqlite_settings(tmp_path)
    upgrade(settings)
    return settings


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
def pg_settings(pg_url: str) -> Settings:
    settings = Settings(environment="test", database_url=pg_url, secret_key="test-secret-" + "x" * 40)
    upgrade(settings)
    return settings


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
