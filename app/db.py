"""Database engine, sessions, the one way the platform writes (a short, retried transaction),
and `Database`, the web app's one door to all of it.

`Database.run` is how a request reaches the database: it waits (on the event loop, with a
deadline) for one of `db_threads` database threads, then opens ONE session in that thread, runs
the service function, and closes the session, which returns its connection, before the request
renders anything. The pool holds exactly `db_threads` connections, so a thread never waits for a
connection; a request that cannot get a thread in time gets `DatabaseBusy` (503 + Retry-After).
`/healthz` uses a small engine of its own, so it answers even when every thread is busy.

SQLite (the default) runs in WAL mode with foreign keys on and a busy timeout, and by default
`synchronous = NORMAL` (`SQLITE_SYNCHRONOUS`): a commit is in the write-ahead log when it returns,
so a killed or crashed server loses nothing it acknowledged; only an operating-system crash or a
power cut can undo the last commits. FULL adds an fsync to every commit (about 3 ms on the
development machine's disk), and since SQLite commits one writer at a time that fsync caps the
whole server at a few hundred writes per second. pysqlite's own
transaction handling is switched off so that we emit BEGIN ourselves: write transactions start
with `BEGIN IMMEDIATE`, taking the write lock up front, so two writers never both read a snapshot
and then fail to upgrade it (SQLITE_BUSY_SNAPSHOT); readers keep plain deferred `BEGIN` and run
concurrently. PostgreSQL (`postgresql+psycopg://...`) runs at READ COMMITTED, where each statement
sees what was committed before it started; the assignment code relies on that (see
`app.services.assignment`).
"""

from __future__ import annotations

import asyncio
import functools
import random
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, TypeVar

import anyio
from sqlalchemy import Engine, create_engine, event, text
from sqlalchemy.engine import make_url
from sqlalchemy.exc import DBAPIError, OperationalError
from sqlalchemy.orm import Session, sessionmaker

from app.config import Settings, ensure_sqlite_folder
from app.errors import DatabaseBusy

T = TypeVar("T")

# Execution option that marks a connection's transaction as a write (BEGIN IMMEDIATE on SQLite).
WRITE_OPTION = "explicable_write"
# SQLSTATEs a PostgreSQL writer may simply retry: serialization failure, deadlock.
_RETRYABLE_SQLSTATES = {"40001", "40P01"}


class RetryTransaction(Exception):
    """Raised inside a write to roll it back and run it again (a lost optimistic race)."""


def make_engine(settings: Settings, *, pool_size: int | None = None, timeout_seconds: float | None = None) -> Engine:
    """An engine for `settings.database_url`, with the SQLite pragmas set on every connection.

    With `pool_size` the pool holds exactly that many connections, no overflow: `Database` sizes
    it to its threads, so a checkout never waits. Without, SQLAlchemy's defaults (the CLI, tests
    and scripts, which run their own threads). `timeout_seconds` bounds connecting (PostgreSQL)
    and waiting for a write lock.
    """
    pooling: dict[str, Any] = {"pool_size": pool_size, "max_overflow": 0} if pool_size else {}
    url = make_url(settings.database_url)
    if url.get_backend_name() == "sqlite":
        ensure_sqlite_folder(settings.database_url)
        busy_ms = settings.sqlite_busy_timeout_ms if timeout_seconds is None else int(timeout_seconds * 1000)
        engine = create_engine(
            url, **pooling, pool_timeout=settings.db_queue_timeout_seconds,
            connect_args={"check_same_thread": False, "timeout": busy_ms / 1000},
        )
        _configure_sqlite(engine, busy_ms, settings.sqlite_synchronous)
        if timeout_seconds is None:  # the health engine writes nothing
            _register_sqlite_writers(engine, busy_ms / 1000)
        return engine
    connect_timeout = max(1, round(timeout_seconds if timeout_seconds is not None else 5))
    # lock_timeout: a row lock held too long (a stuck transaction, an admin's manual UPDATE) ends
    # the wait with an error (503 + Retry-After) as SQLite's busy timeout does, never a hang.
    lock_ms = settings.sqlite_busy_timeout_ms if timeout_seconds is None else int(timeout_seconds * 1000)
    # No pool_pre_ping: it costs a round trip per request. A connection the server dropped (a
    # restart) fails its request with a 503 + Retry-After, and the pool replaces it.
    return create_engine(url, pool_recycle=3600, **pooling,
                         pool_timeout=settings.db_queue_timeout_seconds,
                         connect_args={"connect_timeout": connect_timeout, "options": f"-c lock_timeout={lock_ms}"})


def _configure_sqlite(engine: Engine, busy_timeout_ms: int, synchronous: str) -> None:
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
                # See the module docstring; the setting admits only NORMAL and FULL.
                cursor.execute(f"PRAGMA synchronous = {synchronous}")
        finally:
            cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Any) -> None:
        immediate = conn.get_execution_options().get(WRITE_OPTION, False)
        conn.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")


def engine_of(session: Session) -> Engine:
    """The engine `session` is bound to (its bind can be an Engine or a Connection of one)."""
    bind = session.get_bind()
    return bind if isinstance(bind, Engine) else bind.engine


def make_session_factory(engine: Engine) -> sessionmaker[Session]:
    """Sessions that keep loaded values after commit, so a route can render what it wrote."""
    return sessionmaker(bind=engine, expire_on_commit=False, autoflush=False)


# One lock per SQLite file per process: this process's writers queue for it in turn, instead of
# all polling SQLite's busy handler (which sleeps in growing steps and favours no one).
# Writers in other processes (`serve --workers N`) are still ordered by SQLite's own lock.
@dataclass
class _Writers:
    lock: threading.Lock
    timeout: float


_SQLITE_WRITERS: dict[str, _Writers] = {}
_SQLITE_WRITERS_GUARD = threading.Lock()


def _register_sqlite_writers(engine: Engine, timeout: float) -> None:
    if engine.url.database in (None, "", ":memory:"):
        return
    with _SQLITE_WRITERS_GUARD:
        _SQLITE_WRITERS.setdefault(str(engine.url.database), _Writers(threading.Lock(), timeout))


def end_reads(session: Session) -> None:
    """End the transaction a request's reads left open with COMMIT rather than the ROLLBACK that
    closing the session sends.

    Both end a read-only transaction alike, but psycopg deallocates every statement it had
    prepared on the connection at a ROLLBACK. The short way's statements (`app.services.hot_path`,
    `guarded_write`) run on the same pooled connections, and each read-only page a participant
    loaded sent them back to being parsed and planned again (over a millisecond each for the
    guarded label write): a third of them were re-planned in a 500-participant launch. What is
    left open here is reads: every write goes through `write_transaction`, which commits it (and,
    like this, commits the reads it finds open). A session still holding ORM changes it never
    flushed, which only a bug leaves, is rolled back as before rather than committed.
    """
    if session.in_transaction() and not (session.new or session.dirty or session.deleted):
        session.commit()


@contextmanager
def write_transaction(session: Session) -> Iterator[Session]:
    """One write transaction on `session`: committed on success, rolled back on any error.

    A read transaction the session may have open is closed first (nothing to lose: reads only),
    so the write starts with a fresh snapshot and, on SQLite, with the write lock (after this
    process's other writers, see `_SQLITE_WRITERS`).
    """
    if session.in_transaction():
        session.commit()
    engine = engine_of(session)
    writers = _SQLITE_WRITERS.get(str(engine.url.database)) if engine.dialect.name == "sqlite" else None
    lock = writers.lock if writers is not None else None
    if writers is not None and not writers.lock.acquire(timeout=writers.timeout):
        raise DatabaseBusy()
    try:
        session.connection(execution_options={WRITE_OPTION: True})
        try:
            yield session
            session.commit()
        except BaseException:
            session.rollback()
            raise
    finally:
        if lock is not None:
            lock.release()


def is_retryable(error: BaseException) -> bool:
    """Whether a failed write may be run again at once: lost races and serialization failures.

    SQLite's "database is locked" is not: it comes after the whole busy timeout, and waiting that
    long again would be the 30-second hang participants must never see (see `is_unavailable`).
    """
    if isinstance(error, RetryTransaction):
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


def is_unavailable(error: BaseException) -> bool:
    """Whether an error means "the database cannot serve us now" (locked too long, gone, pool
    exhausted) rather than a bug: such requests are answered 503 + Retry-After."""
    from sqlalchemy.exc import TimeoutError as PoolTimeout

    if isinstance(error, PoolTimeout):
        return True
    if isinstance(error, OperationalError):
        return True  # lock timeouts, refused or dropped connections, server shutting down
    return isinstance(error, DBAPIError) and bool(getattr(error, "connection_invalidated", False))


def database_reachable(engine: Engine) -> bool:
    """True when a trivial query succeeds (used by /healthz)."""
    try:
        with engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        return True
    except Exception:
        return False


# /healthz reuses the answer of a check this recent.
HEALTH_REUSE_SECONDS = 0.5


class _Limiters:
    """Per event loop: the first-come-first-served queue for database threads, and two threads
    reserved for /healthz, with its last answer."""

    def __init__(self, threads: int) -> None:
        # asyncio's semaphore wakes waiters in arrival order and lets no newcomer pass them.
        self.queue = asyncio.Semaphore(threads)
        self.health = anyio.CapacityLimiter(2)
        self.health_check: asyncio.Future[bool] | None = None
        self.health_ok = False
        self.health_checked_at = float("-inf")


class Database:
    """The web app's access to the database: one session per request, on a bounded set of threads.

    Why not FastAPI's per-dependency sessions: every synchronous dependency and the route body
    are separate thread-pool hops, and a session opened in the first one kept its connection
    across all of them (and across waits for the next hop), so ~60 simultaneous arrivals
    exhausted the pool and everyone waited its 30 s timeout. Here the whole database part of a
    request is one function run in one thread hop; the connection is taken when that function
    first queries and given back when it returns.

    The threads are this object's own executor (static files and other thread-pool users never
    delay them), reached with asyncio's `run_in_executor`: anyio's `to_thread` with a capacity
    limiter and a cancel scope cost the event loop about 0.1 ms more per request, a tenth of a
    label's whole CPU.
    """

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.engine = make_engine(settings, pool_size=settings.db_threads)
        self.sessions = make_session_factory(self.engine)
        # A separate small engine for /healthz with short timeouts: it must answer while the
        # request threads are all busy, and quickly say 503 when the database is gone.
        self.health_engine = make_engine(settings, pool_size=2, timeout_seconds=settings.health_timeout_seconds)
        self._threads = ThreadPoolExecutor(settings.db_threads, thread_name_prefix="database")
        self._limiters: dict[int, _Limiters] = {}

    def _limiters_of_this_loop(self) -> _Limiters:
        # asyncio and anyio primitives belong to one event loop; a server has one, tests may make several.
        loop = id(asyncio.get_running_loop())
        if loop not in self._limiters:
            self._limiters[loop] = _Limiters(self.settings.db_threads)
        return self._limiters[loop]

    async def run(self, work: Callable[..., T], /, **kwargs: Any) -> T:
        """`work(session, **kwargs)` in a database thread with a session of its own.

        Waits at most `db_queue_timeout_seconds` for a thread, first come first served; then
        `DatabaseBusy`. A database that is locked or unreachable is `DatabaseBusy` too.
        """
        queue = self._limiters_of_this_loop().queue
        if queue.locked():  # else acquire() returns at once, and a timer would be wasted
            try:
                async with asyncio.timeout(self.settings.db_queue_timeout_seconds):
                    await queue.acquire()
            except TimeoutError:
                raise DatabaseBusy() from None
        else:
            await queue.acquire()
        try:
            done = asyncio.get_running_loop().run_in_executor(
                self._threads, functools.partial(self._in_session, work, kwargs))
            return await _uncancellable(done)
        finally:
            queue.release()

    def _in_session(self, work: Callable[..., T], kwargs: dict[str, Any]) -> T:
        try:
            with self.sessions() as session:
                result = work(session, **kwargs)
                end_reads(session)
                return result
        except Exception as error:
            if is_unavailable(error):
                raise DatabaseBusy() from error
            raise

    async def healthy(self) -> bool:
        """Whether the database answered a trivial query within `health_timeout_seconds`.

        One check at a time and its answer reused for `HEALTH_REUSE_SECONDS`: under load a
        thousand /healthz requests cost one query, and each answers within the timeout.
        """
        state = self._limiters_of_this_loop()
        if time.monotonic() - state.health_checked_at < HEALTH_REUSE_SECONDS:
            return state.health_ok
        if state.health_check is None or state.health_check.done():
            state.health_check = asyncio.ensure_future(self._check_health(state))
        try:
            return await asyncio.wait_for(asyncio.shield(state.health_check), self.settings.health_timeout_seconds)
        except TimeoutError:
            return False

    async def _check_health(self, state: _Limiters) -> bool:
        ok = False
        with anyio.move_on_after(self.settings.health_timeout_seconds):
            ok = await anyio.to_thread.run_sync(database_reachable, self.health_engine, limiter=state.health,
                                                abandon_on_cancel=True)
        state.health_ok, state.health_checked_at = ok, time.monotonic()
        return ok

    def dispose(self) -> None:
        """Give back every connection. The app may be served again (a test's second client):
        a fresh executor starts its threads only when a request needs one."""
        self._threads.shutdown(wait=True)
        self._threads = ThreadPoolExecutor(self.settings.db_threads, thread_name_prefix="database")
        self.engine.dispose()
        self.health_engine.dispose()


async def _uncancellable(done: asyncio.Future[T]) -> T:
    """The result of work that has started: a write that committed is always answered as such,
    so a cancelled request still waits for it (and then ends cancelled)."""
    cancelled = False
    while not done.done():
        try:
            await asyncio.shield(done)
        except asyncio.CancelledError:
            cancelled = True
    if cancelled:
        raise asyncio.CancelledError()
    return done.result()
