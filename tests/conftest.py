"""Fixtures shared by every test directory. The IPC helpers live in tests/ipc_benchmarks.py."""

from __future__ import annotations

from pathlib import Path

import pytest
from ipc_benchmarks import IPC_DIR, IPC_MISSING, ipc_available


@pytest.fixture
def ipc_dir() -> Path:
    """../shared/ipc, or skip."""
    if not ipc_available():
        pytest.skip(IPC_MISSING)
    return IPC_DIR


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:  # type: ignore[no-untyped-def]
    """Say plainly when the PostgreSQL half of the database tests did not run."""
    skipped = terminalreporter.stats.get("skipped", [])
    if any("PostgreSQL not reachable" in str(getattr(r, "longrepr", "")) for r in skipped):
        terminalreporter.write_sep("!", "PostgreSQL at 127.0.0.1:5432 did not answer: the database tests ran on "
                                        "SQLite only", yellow=True)
