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
