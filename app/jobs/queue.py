"""The PostgreSQL backend: procrastinate, its queue in the platform's own database.

One procrastinate task, `explicable.run_job_task(task_id)`, runs one `JobTask` through the
same `app.jobs.runner.execute_task` every backend uses; a generation job defers one per test
problem, so every worker of a lab (`explicable worker`, on as many machines as it has) takes
its share. Procrastinate's tables live beside the platform's and are created on first use
(`ensure_schema`, under an advisory lock so concurrent workers do not race).

Why procrastinate: the queue lives in the database the platform already runs (no broker to
operate), workers LISTEN for new jobs, and a job is a row with a status, as ours are. Our own
rows stay the record the dashboard reads; procrastinate's rows only carry the wake-up.
"""

from __future__ import annotations

import asyncio
import signal
import threading
from functools import lru_cache
from typing import Any

import procrastinate
from sqlalchemy.engine import make_url

QUEUE = "explicable"
TASK_NAME = "explicable.run_job_task"
_SCHEMA_LOCK = 0x45585043  # advisory lock id while creating procrastinate's tables ("EXPC")


def conninfo(database_url: str) -> str:
    """libpq connection string of a SQLAlchemy PostgreSQL URL."""
    url = make_url(database_url)
    if url.get_backend_name() != "postgresql":
        raise ValueError(f"procrastinate needs PostgreSQL, not {url.get_backend_name()}")
    parts = {"host": url.host, "port": url.port, "user": url.username, "password": url.password,
             "dbname": url.database}
    return " ".join(f"{k}={_quote(str(v))}" for k, v in parts.items() if v is not None)


def _quote(value: str) -> str:
    if value and not any(c in value for c in " '\\"):
        return value
    return "'" + value.replace("\\", "\\\\").replace("'", "\\'") + "'"


@lru_cache(maxsize=4)
def make_app(database_url: str) -> procrastinate.App:
    """The procrastinate app of a database (one per URL and process)."""
    app = procrastinate.App(connector=procrastinate.PsycopgConnector(conninfo=conninfo(database_url)))

    @app.task(name=TASK_NAME, queue=QUEUE)
    def run_job_task(task_id: int) -> None:
        from app.jobs.runner import execute_task, worker_name

        execute_task(_session_factory(database_url), task_id, worker=worker_name())

    return app


@lru_cache(maxsize=4)
def _session_factory(database_url: str) -> Any:
    from app.config import Settings
    from app.db import make_engine, make_session_factory

    return make_session_factory(make_engine(Settings(database_url=database_url)))


def ensure_schema(database_url: str) -> None:
    """Create procrastinate's tables if this database has none yet."""
    import psycopg

    with psycopg.connect(conninfo(database_url), autocommit=True) as conn:
        conn.execute("SELECT pg_advisory_lock(%s)", (_SCHEMA_LOCK,))
        try:
            present = conn.execute("SELECT to_regclass('procrastinate_jobs') IS NOT NULL").fetchone()
            if present and not present[0]:
                conn.execute(procrastinate.schema.SchemaManager.get_schema())  # type: ignore[arg-type]
        finally:
            conn.execute("SELECT pg_advisory_unlock(%s)", (_SCHEMA_LOCK,))


def defer_tasks(settings: Any, task_ids: list[int]) -> None:
    """Queue one procrastinate job per task (after the tasks' rows were committed)."""
    ensure_schema(settings.database_url)
    app = make_app(settings.database_url)
    task = app.tasks[TASK_NAME]
    with _OPEN_LOCK:
        app.open()
        try:
            for task_id in task_ids:
                task.defer(task_id=task_id)
        finally:
            app.close()


_OPEN_LOCK = threading.Lock()


def run_worker(database_url: str, *, concurrency: int = 1, on_ready: Any = None) -> None:
    """Run a worker until SIGINT/SIGTERM: recovery first, then the queue, one task at a time
    per `concurrency`. A task running at a stop signal is marked failed with that reason."""
    from app.jobs.recovery import recover

    ensure_schema(database_url)
    recover(_session_factory(database_url))
    app = make_app(database_url)
    if on_ready is not None:
        on_ready()
    asyncio.run(_work(app, database_url, concurrency))


async def _work(app: procrastinate.App, database_url: str, concurrency: int) -> None:
    async with app.open_async():
        worker = asyncio.create_task(app.run_worker_async(
            queues=[QUEUE], concurrency=concurrency, install_signal_handlers=False, delete_jobs="successful",
            fetch_job_polling_interval=2.0, name=_name()))
        loop = asyncio.get_running_loop()
        stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        done, _ = await asyncio.wait({worker, asyncio.create_task(stop.wait())},
                                     return_when=asyncio.FIRST_COMPLETED)
        if worker not in done:
            _fail_running(database_url, "the worker was stopped (signal) while it ran; start the job again")
            worker.cancel()
            try:
                await worker
            except (asyncio.CancelledError, Exception):
                pass


def _name() -> str:
    from app.jobs.runner import worker_name

    return worker_name()


def _fail_running(database_url: str, reason: str) -> None:
    """Mark the tasks this process runs failed (it is stopping before they end)."""
    from sqlalchemy import update

    from app.db import run_write
    from app.jobs.runner import abandon_queued, conclude_if_done, worker_name
    from app.models import JobTask, utcnow

    factory = _session_factory(database_url)
    me = worker_name()
    with factory() as session:
        jobs = run_write(session, lambda s: [
            row[0] for row in s.execute(
                update(JobTask).where(JobTask.worker == me, JobTask.status == "running")
                .values(status="failed", error=reason, finished_at=utcnow()).returning(JobTask.job_id))])
    for job_id in set(jobs):
        with factory() as session:
            run_write(session, lambda s, job_id=job_id: abandon_queued(s, job_id, reason))
        conclude_if_done(factory, job_id)
