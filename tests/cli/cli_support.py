"""Helpers of the CLI tests that use a database: run a command, count what was stored."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session
from typer.testing import CliRunner

from app.cli import cli
from app.models import Plan, PlanSlot, Study, StudyVersion

REPO = Path(__file__).resolve().parents[2]
CAR, DELIVERY = str(REPO / "studies" / "car"), str(REPO / "studies" / "delivery")


def run(env: dict[str, str], *args: str) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of `explicable ARGS...` under `env`."""
    result = CliRunner().invoke(cli, list(args), env=env)
    return result.exit_code, result.stdout, result.stderr


def counts(env: dict[str, str]) -> dict[str, int]:
    """Rows per table of the studies' content in env's database."""
    engine = create_engine(env["DATABASE_URL"])
    with Session(engine) as s:
        out = {m.__tablename__: s.scalar(select(func.count()).select_from(m)) or 0
               for m in (Study, StudyVersion, Plan, PlanSlot)}
    engine.dispose()
    return out
