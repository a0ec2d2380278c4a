"""Migrations 0006 (jobs, job_tasks, model_versions, publications), 0007 (the study version's
package archive) and 0008 (the index of lapsed assignments) go down and up again cleanly on
SQLite and PostgreSQL."""

from __future__ import annotations

from collections.abc import Callable

import pytest
from sqlalchemy import inspect
from sqlalchemy.engine import Inspector

from app.config import Settings
from app.db import make_engine
from app.migrate import downgrade, upgrade

TABLES = {"jobs", "job_tasks", "model_versions", "publications"}


def _inspected(settings: Settings, look: Callable[[Inspector], set[str]]) -> set[str]:
    engine = make_engine(settings)
    try:
        return look(inspect(engine))
    finally:
        engine.dispose()


def _tables(settings: Settings) -> set[str]:
    return _inspected(settings, lambda schema: set(schema.get_table_names()))


def _indexes(settings: Settings, table: str) -> set[str]:
    return _inspected(settings, lambda schema: {ix["name"] for ix in schema.get_indexes(table)})


def _columns(settings: Settings, table: str) -> set[str]:
    return _inspected(settings, lambda schema: {c["name"] for c in schema.get_columns(table)})


@pytest.mark.parametrize("backend", ["sqlite_settings", "pg_settings"])
def test_0006_to_0008_downgrade_and_upgrade(backend: str, request: pytest.FixtureRequest) -> None:
    settings: Settings = request.getfixturevalue(backend)
    assert TABLES <= _tables(settings) and "package_zip" in _columns(settings, "study_versions")
    assert "ix_assignments_lapsed" in _indexes(settings, "assignments")
    assert downgrade(settings, "-1").current == "0007"
    assert "ix_assignments_lapsed" not in _indexes(settings, "assignments")
    assert downgrade(settings, "-1").current == "0006"
    assert "package_zip" not in _columns(settings, "study_versions")
    assert downgrade(settings, "-1").current != "0006"
    assert not TABLES & _tables(settings)
    assert upgrade(settings).current == "0008"
    assert TABLES <= _tables(settings) and "package_zip" in _columns(settings, "study_versions")
    assert "ix_assignments_lapsed" in _indexes(settings, "assignments")
