"""The SQLite worker process for the lifetime of `explicable serve` (see `sqlite_worker`)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from app.config import Settings


@contextmanager
def embedded_worker(settings: Settings, *, enabled: bool = True) -> Iterator[None]:
    """Start the worker on SQLite (after failing the tasks a dead server left running), stop it
    when the block ends. On PostgreSQL nothing starts here: `explicable worker` serves the queue."""
    if not enabled or not settings.is_sqlite:
        yield
        return
    from app.db import make_engine, make_session_factory
    from app.jobs.recovery import recover
    from app.jobs.sqlite_worker import start, stop

    engine = make_engine(settings)
    try:
        recover(make_session_factory(engine))
    finally:
        engine.dispose()
    process = start(settings.database_url)
    try:
        yield
    finally:
        stop(process)
