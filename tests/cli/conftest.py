"""Fixtures of the CLI tests that use a database: a SQLite file per test, a migrated copy of the
car study package to edit."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cli_support import CAR, run  # noqa: E402


@pytest.fixture
def env(tmp_path: Path) -> dict[str, str]:
    return {"DATABASE_URL": f"sqlite:///{tmp_path / 'cli.db'}", "ENVIRONMENT": "test",
            "SECRET_KEY": "cli-tests-" + "k" * 40}


@pytest.fixture
def car_copy(env: dict[str, str], tmp_path: Path) -> Path:
    """A migrated database and a copy of the car study package, for a test to edit."""
    assert run(env, "db", "upgrade")[0] == 0
    copy = tmp_path / "car"
    shutil.copytree(CAR, copy)
    return copy
