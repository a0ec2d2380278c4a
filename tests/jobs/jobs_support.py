"""Helpers of the job tests: session factories, worker subprocess environments, waiting."""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from sqlalchemy.orm import Session, sessionmaker

from app.config import Settings
from app.db import make_engine, make_session_factory

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]


def factory_for(settings: Settings) -> Iterator[sessionmaker[Session]]:
    engine = make_engine(settings)
    try:
        yield make_session_factory(engine)
    finally:
        engine.dispose()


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
