"""Where the real IPC benchmarks live, and how tests parametrize over them.

The benchmarks are read from ../shared/ipc beside the repository (never copied in); the path is
computed from this file so a fresh clone with shared/ beside it finds them. When they are absent,
the tests that need them are skipped with a reason that says where they were looked for.

Test modules import these helpers as `from ipc_benchmarks import ...` (tests/ is on sys.path via
tests/conftest.py). Not from `conftest`: several conftest.py files exist, and pytest keeps only
the last one imported under that module name.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
IPC_DIR = (REPO / ".." / "shared" / "ipc").resolve()
IPC_MISSING = f"IPC benchmarks not found at {IPC_DIR} (expected ../shared/ipc beside the repository)"


@dataclass(frozen=True)
class IpcInstance:
    """One row of fd_costs.tsv: a domain/problem pair with Fast Downward's optimal cost."""

    domain: Path
    problem: Path
    cost: int
    length: int

    @property
    def id(self) -> str:
        return f"{self.problem.parent.name}/{self.problem.stem}"


def ipc_available() -> bool:
    return (IPC_DIR / "fd_costs.tsv").is_file()


def ipc_instances() -> list[IpcInstance]:
    """Every pair listed in ../shared/ipc/fd_costs.tsv ([] when the benchmarks are absent)."""
    if not ipc_available():
        return []
    with open(IPC_DIR / "fd_costs.tsv", encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    return [IpcInstance(IPC_DIR / r["domain"], IPC_DIR / r["problem"], int(r["fd_optimal_cost"]),
                        int(r["length"])) for r in rows]


def ipc_params(*, only: set[str] | None = None) -> list[object]:
    """`pytest.param`s over the IPC instances (ids like "gripper/prob01"), optionally only the
    named ids; a single skipped param when the benchmarks are absent, so the skip is visible."""
    found = [pytest.param(i, id=i.id) for i in ipc_instances() if only is None or i.id in only]
    return found or [pytest.param(None, id="no-ipc", marks=pytest.mark.skip(reason=IPC_MISSING))]


def ipc_instance(instance_id: str) -> IpcInstance:
    """One instance by id, or skip the calling test when the benchmarks are absent."""
    for i in ipc_instances():
        if i.id == instance_id:
            return i
    pytest.skip(IPC_MISSING if not ipc_available() else f"{instance_id} is not in fd_costs.tsv")
