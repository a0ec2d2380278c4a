"""Fixtures for the job machinery: a migrated SQLite database or a throwaway PostgreSQL one,
session factories on them, and worker subprocesses that know the test kind (`sleepy_kind`)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from sqlalchemy.orm import Session, sessionmaker

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO / "tests" / "app"))

import sleepy_kind  # noqa: E402,F401  (registers "test-sleep")
from webtest_support import postgres_available  # noqa: E402

from app.config import Settings  # noqa: E402
from app.db import make_engine, make_session_factory  # noqa: E402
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


def factory_for(settings: Settings) -> Iterator[sessionmaker[Session]]:
    engine = make_engine(settings)
    try:
        yield make_session_factory(engine)
    finally:
        engine.dispose()


@pytest.fixture
def factory(sqlite_settings: Settings) -> Iterator[sessionmaker[Session]]:
    yield from factory_for(sqlite_settings)


def worker_env(settings: Settings, **extra: str) -> dict[str, str]:
    """The environment of a worker subprocess: the database, and the test kind importable."""
    path = os.pathsep.join([str(HERE), str(REPO), os.environ.get("PYTHONPATH", "")])
    return dict(os.environ, DATABASE_URL=settings.database_url, EXPLICABLE_JOB_MODULES="sleepy_kind",
                PYTHONPATH=path, ENVIRONMENT="test", SECRET_KEY=settings.secret_key, **extra)


def wait_for(condition: Callable[[], bool], timeout: float = 30.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


def stop_process(process: subprocess.Popen[bytes]) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
