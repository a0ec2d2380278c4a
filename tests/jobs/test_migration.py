"""Migration 0006 (jobs, job_tasks, model_versions, publications) goes down and up again cleanly
on SQLite and PostgreSQL."""

from __future__ import annotations

import pytest
from sqlalchemy import inspect

from app.config import Settings
from app.db import make_engine
from app.migrate import downgrade, upgrade

TABLES = {"jobs", "job_tasks", "model_versions", "publications"}


def _tables(settings: Settings) -> set[str]:
    engine = make_engine(settings)
    try:
        return set(inspect(engine).get_table_names())
    finally:
        engine.dispose()


@pytest.mark.parametrize("backend", ["sqlite_settings", "pg_settings"])
def test_0006_downgrades_and_upgrades(backend: str, request: pytest.FixtureRequest) -> None:
    settings: Settings = request.getfixturevalue(backend)
    assert TABLES <= _tables(settings)
    assert downgrade(settings, "-1").current != "0006"
    assert not TABLES & _tables(settings)
    assert upgrade(settings).current == "0006"
    assert TABLES <= _tables(settings)
