"""Database engine, sessions and the one way the platform writes: a short, retried transaction.

SQLite (the default) runs in WAL mode with foreign keys on and a busy timeout. pysqlite's own
transaction handling is switched off so that we emit BEGIN ourselves: write transactions start
with `BEGIN IMMEDIATE`, taking the write lock up front, so two writers never both read a snapshot
and then fail to upgrade it (SQLITE_BUSY_SNAPSHOT); readers keep plain deferred `BEGIN` and run
concurrently. PostgreSQL (`postgresql+psycopg://...`) runs at READ COMMITTED, where each statement
sees what was committed before it started; the assignment code relies on that (see
`app.services.assignment`).
"""

from __future__ import annotations

import random
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.engine import make_url
from sqlalchemy.exc import DBAPIError, OperationalError
from sqlalchemy.orm import Session, sessionmaker

from app.config import Settings, ensure_sqlite_folder

T = TypeVar("T")

# Execution option that marks a connection's transaction as a write (BEGIN IMMEDIATE on SQLite).
WRITE_OPTION = "explicable_write"
# SQLSTATEs a PostgreSQL writer may simply retry: serialization failure, deadlock.
_RETRYABLE_SQLSTATES = {"40001", "40P01"}


class RetryTransaction(Exception):
    """Raised inside a write to roll it back and run it again (a lost optimistic race)."""


def make_engine(settings: Settings) -> Engine:
    """An engine for `settings.database_url`, with the SQLite pragmas set on every connection."""
    url = make_url(settings.database_url)
    if url.get_backend_name() == "sqlite":
        ensure_sqlite_folder(settings.database_url)
        engine = create_engine(
            url,
            connect_args={"check_same_thread": False, "timeout": settings.sqlite_busy_timeout_ms / 1000},
        )
        _configure_sqlite(engine, settings.sqlite_busy_timeout_ms)
        return engine
    return create_engine(url, pool_pre_ping=True, pool_size=10, max_overflow=20)


def _configure_sqlite(engine: Engine, busy_timeout_ms: int) -> None:
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        # Take over transaction control from pysqlite (it would BEGIN lazily before DML only).
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        try:
            cursor.execute("PRAGMA foreign_keys = ON")
            cursor.execute(f"PRAGMA busy_timeout = {int(busy_timeout_ms)}")
            if engine.url.database not in (None, "", ":memory:"):
                cursor.execute("PRAGMA journal_mode = WAL")
                # FULL: a committed (acknowledged) response survives power loss too; WAL's
                # usual NORMAL could drop the last few commits.
                cursor.execute("PRAGMA synchronous = FULL")
        finally:
            cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Any) -> None:
        immediate = conn.get_execution_options().get(WRITE_OPTION, False)
        conn.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")


def make_session_factory(engine: Engine) -> sessionmaker[Session]:
    """Sessions that keep loaded values after commit, so a route can render what it wrote."""
    return sessionmaker(bind=engine, expire_on_commit=False, autoflush=False)


@contextmanager
def write_transaction(session: Session) -> Iterator[Session]:
    """One write transaction on `session`: committed on success, rolled back on any error.

    A read transaction the session may have open is closed first (nothing to lose: reads only),
    so the write starts with a fresh snapshot and, on SQLite, with the write lock.
    """
    if session.in_transaction():
        session.commit()
    session.connection(execution_options={WRITE_OPTION: True})
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise


def is_retryable(error: BaseException) -> bool:
    """Whether a failed write may be run again unchanged: lock timeouts and serialization."""
    if isinstance(error, RetryTransaction):
        return True
    if isinstance(error, OperationalError) and "locked" in str(error.orig).lower():
        return True
    if isinstance(error, DBAPIError):
        sqlstate = getattr(error.orig, "sqlstate", None)
        return sqlstate in _RETRYABLE_SQLSTATES
    return False


def run_write(session: Session, work: Callable[[Session], T], *, attempts: int = 8) -> T:
    """Run `work(session)` in a write transaction, retrying lost races with jittered backoff.

    `work` must be safe to run again from the start (it reads what it needs inside the
    transaction). The result is returned only after the commit succeeded: callers acknowledge
    a response to the participant only then.
    """
    for attempt in range(1, attempts + 1):
        try:
            with write_transaction(session):
                return work(session)
        except Exception as error:
            if attempt == attempts or not is_retryable(error):
                raise
            time.sleep(min(0.5, 0.005 * 2**attempt) * (0.5 + random.random()))
    raise AssertionError("unreachable")  # pragma: no cover


def database_reachable(engine: Engine) -> bool:
    """True when a trivial query succeeds (used by /healthz)."""
    try:
        with engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        return True
    except Exception:
        return False
