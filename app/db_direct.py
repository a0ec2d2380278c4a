"""The participant's per-step writes ("shown", label) run straight on a pooled DBAPI connection.

Why: in a database thread, SQLAlchemy's Session, connection, transaction and execution-context
objects, built anew around the same two statements on every request, were about three quarters
of a step's time (py-spy on the in-process request loop; the statements themselves the rest).
Here a Core statement is compiled once per dialect, its parameters go through the bound types'
own bind processors and its result columns through their result processors, so what is
written and read is exactly what SQLAlchemy would write and read; the SQL runs on the cursor of
a connection checked out of the engine's pool (its connect-time pragmas applied as always).

The statements' reads cannot go stale before their one writing statement (see
`app.services.hot_path`), so on PostgreSQL they run outside a transaction, each committing itself
(two round trips fewer than BEGIN ... COMMIT, and as durable: the write has committed when it
returns); a write of several statements (a plan's submit, `app.services.plan_submit`) calls
`DirectConnection.begin` before them, and they commit together. On SQLite the whole work runs
in a write transaction (this process's writers lock, then BEGIN IMMEDIATE: there BEGIN and
COMMIT are calls, not round trips, and the lock orders the writers).
DBAPI errors become SQLAlchemy's exception classes (`DBAPIError.instance`), so callers and
`Database.run` treat them as on every other path (a lost race reruns the full path, a locked or
lost database is a 503), and a connection the server dropped is invalidated, not reused.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, TypeVar

from sqlalchemy import Engine
from sqlalchemy.engine import Dialect
from sqlalchemy.exc import DBAPIError
from sqlalchemy.sql import ClauseElement

from app.db import _SQLITE_WRITERS, RetryTransaction
from app.errors import DatabaseBusy

T = TypeVar("T")
Processor = Callable[[Any], Any] | None


@dataclass(frozen=True)
class _Compiled:
    sql: str
    literals: dict[str, Any]  # values the statement itself carries (`literal(0)`)
    binds: tuple[tuple[str, Processor], ...]
    results: tuple[Processor, ...]


class DirectStatement:
    """A Core statement compiled once per dialect, for `DirectConnection`."""

    def __init__(self, statement: ClauseElement) -> None:
        self.statement = statement
        self._compiled: dict[str, _Compiled] = {}

    def compiled(self, dialect: Dialect) -> _Compiled:
        found = self._compiled.get(dialect.name)
        if found is None:
            # Named parameters on SQLite too (its driver takes them), so every value is passed by name.
            target = type(dialect)(paramstyle="named") if dialect.name == "sqlite" else dialect
            compiled = self.statement.compile(dialect=target)
            binds = tuple((name, bind.type.dialect_impl(dialect).bind_processor(dialect))
                          for name, bind in compiled.binds.items())
            literals = {name: bind.effective_value for name, bind in compiled.binds.items() if not bind.required}
            columns = getattr(self.statement, "exported_columns", ())
            results = tuple(column.type.dialect_impl(dialect).result_processor(dialect, None) for column in columns)
            found = self._compiled[dialect.name] = _Compiled(compiled.string, literals, binds, results)
        return found


class DirectConnection:
    """One pooled DBAPI connection for the length of a short write."""

    def __init__(self, engine: Engine, driver: Any) -> None:
        self.engine = engine
        self.dialect = engine.dialect
        self.driver = driver
        self.in_transaction = False  # on PostgreSQL, once `begin` was called

    def begin(self) -> None:
        """The statements from here on are one transaction, committed when `work` returns a result
        and rolled back when it returns None or raises: for a write of several statements. Reads
        before it ran each on its own (PostgreSQL); on SQLite the whole `work` is one transaction
        already, so this changes nothing there."""
        if self.dialect.name != "sqlite" and not self.in_transaction:
            self.driver.autocommit = False  # psycopg opens the transaction with the next statement
            self.in_transaction = True

    def execute(self, statement: DirectStatement, params: Mapping[str, Any]) -> list[tuple[Any, ...]]:
        """The statement's rows, each value as SQLAlchemy's result processing gives it."""
        compiled = statement.compiled(self.dialect)
        given = {**compiled.literals, **params}
        values = {name: (given[name] if processor is None else processor(given[name]))
                  for name, processor in compiled.binds}
        cursor = self.driver.cursor()
        try:
            cursor.execute(compiled.sql, values)
            rows: Sequence[Sequence[Any]] = cursor.fetchall() if cursor.description is not None else []
        except self.dialect.loaded_dbapi.Error as error:
            raise _wrapped(self.dialect, compiled.sql, values, error) from error
        finally:
            cursor.close()
        if not any(compiled.results):
            return [tuple(row) for row in rows]
        return [tuple(value if processor is None else processor(value)
                      for value, processor in zip(row, compiled.results, strict=True)) for row in rows]


def _wrapped(dialect: Dialect, sql: str, params: Mapping[str, Any], error: Exception) -> BaseException:
    """The DBAPI error as SQLAlchemy raises it (OperationalError, IntegrityError, ...)."""
    return DBAPIError.instance(sql, dict(params), error, dialect.loaded_dbapi.Error, dialect=dialect)


@contextmanager
def _checked_out(engine: Engine) -> Iterator[Any]:
    """A pooled connection (a fresh one if the pool's was dropped by the server)."""
    fairy = engine.raw_connection()
    try:
        yield fairy
    except DBAPIError as error:
        if error.orig is not None and engine.dialect.is_disconnect(error.orig, fairy.driver_connection, None):
            fairy.invalidate(error.orig)
        raise
    finally:
        fairy.close()


def run_direct_write(engine: Engine, work: Callable[[DirectConnection], T | None]) -> T | None:
    """`work` on a direct connection in the short write's transaction; None (from `work`, or a
    unique-constraint race lost to a concurrent request) sends the caller the full way, with
    nothing written. A database that is locked or unreachable is `DatabaseBusy`."""
    from sqlalchemy.exc import IntegrityError, OperationalError

    try:
        if engine.dialect.name == "sqlite":
            return _sqlite_write(engine, work)
        return _autocommit(engine, work)
    except (RetryTransaction, IntegrityError):
        return None
    except OperationalError as error:
        raise DatabaseBusy() from error


def _sqlite_write(engine: Engine, work: Callable[[DirectConnection], T | None]) -> T | None:
    writers = _SQLITE_WRITERS.get(str(engine.url.database))
    if writers is not None and not writers.lock.acquire(timeout=writers.timeout):
        raise DatabaseBusy()
    try:
        with _checked_out(engine) as fairy:
            driver = fairy.driver_connection
            try:
                driver.execute("BEGIN IMMEDIATE")
            except engine.dialect.loaded_dbapi.Error as error:
                raise _wrapped(engine.dialect, "BEGIN IMMEDIATE", {}, error) from error
            try:
                result = work(DirectConnection(engine, driver))
                if result is None:
                    driver.rollback()
                else:
                    driver.commit()
                return result
            except BaseException:
                driver.rollback()
                raise
    finally:
        if writers is not None:
            writers.lock.release()


def _autocommit(engine: Engine, work: Callable[[DirectConnection], T | None]) -> T | None:
    with _checked_out(engine) as fairy:
        driver = fairy.driver_connection
        driver.autocommit = True  # each statement commits itself: it has when it returns
        connection = DirectConnection(engine, driver)
        try:
            result = work(connection)
            if connection.in_transaction:  # `begin` was called: commit or undo its writes
                _end(engine, driver, commit=result is not None)
            return result
        except BaseException:
            if connection.in_transaction and not driver.closed:
                try:
                    driver.rollback()
                except Exception:
                    fairy.invalidate()  # a connection in an unknown state never goes back to the pool
            raise
        finally:
            if not driver.closed:
                driver.autocommit = False  # as the pool hands connections out


def _end(engine: Engine, driver: Any, *, commit: bool) -> None:
    try:
        driver.commit() if commit else driver.rollback()
    except engine.dialect.loaded_dbapi.Error as error:
        raise _wrapped(engine.dialect, "COMMIT" if commit else "ROLLBACK", {}, error) from error


def run_direct_read(engine: Engine, work: Callable[[DirectConnection], T | None]) -> T | None:
    """`work`'s reads on a direct connection, each statement committing itself (no BEGIN, no
    ROLLBACK: on PostgreSQL two round trips fewer), so each sees what was committed when it
    started. A database that is locked or unreachable is `DatabaseBusy`."""
    from sqlalchemy.exc import OperationalError

    try:
        if engine.dialect.name == "sqlite":  # pysqlite's own transactions are off (`app.db`): autocommit
            with _checked_out(engine) as fairy:
                return work(DirectConnection(engine, fairy.driver_connection))
        return _autocommit(engine, work)
    except OperationalError as error:
        raise DatabaseBusy() from error
