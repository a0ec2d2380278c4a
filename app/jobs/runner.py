"""Run job tasks: claim, execute under a watcher thread, store the outcome, conclude the job.

Every backend goes through `execute_task`: the SQLite worker process, procrastinate's workers
and the CLI's foreground run. Writes that end a task are conditional on the task still being
`running` under this worker, so a task that recovery already declared dead (its heartbeat
stopped) is never overwritten by a late finisher. The job is concluded by whichever process
ends its last task: a conditional UPDATE on `jobs.finished_at` elects exactly one.
"""

from __future__ import annotations

import os
import socket
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from sqlalchemy import exists, func, select, update
from sqlalchemy.orm import Session, sessionmaker

from app.db import run_write
from app.jobs.context import JobCancelled, ProgressCallback, TaskContext
from app.jobs.registry import get_kind
from app.models import JOB_FINISHED, Job, JobTask, utcnow

#: How often the watcher writes progress and reads the cancel flag (seconds).
POLL_SECONDS = 0.5
#: How often a running task's heartbeat is written even when nothing else changed.
HEARTBEAT_SECONDS = 2.0


def worker_name() -> str:
    """`host:pid`: which process runs a task (recovery checks the pid on the same host)."""
    return f"{socket.gethostname()}:{os.getpid()}"


@dataclass(frozen=True)
class TaskRef:
    task_id: int
    job_id: int
    key: str


def claim(session_factory: sessionmaker[Session], task_id: int, *, worker: str) -> bool:
    """Take a queued task for `worker`; False when another worker (or a cancel) got there first."""
    def work(session: Session) -> bool:
        now = utcnow()
        taken = session.execute(
            update(JobTask).where(JobTask.id == task_id, JobTask.status == "queued")
            .values(status="running", worker=worker, started_at=now, heartbeat_at=now)
        ).rowcount
        if taken:
            job_id = session.scalar(select(JobTask.job_id).where(JobTask.id == task_id))
            session.execute(update(Job).where(Job.id == job_id, Job.status == "queued")
                            .values(status="running", started_at=now))
        return bool(taken)

    with session_factory() as session:
        return run_write(session, work)


def next_queued(session_factory: sessionmaker[Session], *, backend: str) -> TaskRef | None:
    """The oldest queued task of a `backend` job (jobs first come, first served)."""
    with session_factory() as session:
        row = session.execute(
            select(JobTask.id, JobTask.job_id, JobTask.key).join(Job, Job.id == JobTask.job_id)
            .where(JobTask.status == "queued", Job.backend == backend, Job.cancel_requested.is_(False))
            .order_by(JobTask.job_id, JobTask.position).limit(1)
        ).first()
    return None if row is None else TaskRef(row[0], row[1], row[2])


def execute_task(session_factory: sessionmaker[Session], task_id: int, *, worker: str,
                 claimed: bool = False, on_progress: ProgressCallback | None = None) -> str | None:
    """Run one task to its end and return its final status (None: it was not ours to run)."""
    if not claimed and not claim(session_factory, task_id, worker=worker):
        return None
    with session_factory() as session:
        task = session.get(JobTask, task_id)
        if task is None or task.status != "running" or task.worker != worker:
            return None
        job = session.get(Job, task.job_id)
        assert job is not None
        job_id, key, kind_name, parameters = job.id, task.key, job.kind, dict(job.parameters)
    ctx = TaskContext(job_id=job_id, key=key, worker=worker, session_factory=session_factory,
                      on_progress=on_progress)
    status, result, error = "failed", None, None
    with _watching(session_factory, ctx, task_id):
        try:
            kind = get_kind(kind_name)
            result = kind.run(ctx, parameters, key)
            status = "cancelled" if ctx.cancelled or (result or {}).get("cancelled") else "succeeded"
        except JobCancelled:
            status = "cancelled"
        except Exception as exc:
            error = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
            ctx.log(f"failed: {error}")
            ctx.log(traceback.format_exc(limit=8).replace("\n", " | "))
    _finish_task(session_factory, ctx, task_id, worker, status, result, error)
    conclude_if_done(session_factory, job_id)
    return status


@contextmanager
def _watching(session_factory: sessionmaker[Session], ctx: TaskContext, task_id: int) -> Iterator[None]:
    """Run the watcher thread (progress, log, heartbeat, cancel) for as long as the task runs."""
    stop = threading.Event()
    thread = threading.Thread(target=_watch, args=(session_factory, ctx, task_id, stop),
                              name=f"job-watch-{task_id}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def _watch(session_factory: sessionmaker[Session], ctx: TaskContext, task_id: int,
           stop: threading.Event) -> None:
    last_beat = 0.0
    while not stop.wait(POLL_SECONDS):
        progress, lines = ctx.take_updates()
        now = time.monotonic()
        try:
            if progress is not None or lines or now - last_beat >= HEARTBEAT_SECONDS:
                _write_progress(session_factory, ctx, task_id, progress, lines)
                last_beat = now
            if ctx.cancelled or cancel_requested(session_factory, ctx.job_id):
                ctx.cancel()  # again on every poll: a delivery can be lost (TaskContext.cancel)
        except Exception:  # a busy database must not kill the task: try again next tick
            continue
    progress, lines = ctx.take_updates()
    if progress is not None or lines:
        _write_progress(session_factory, ctx, task_id, progress, lines)


def request_cancel(session_factory: sessionmaker[Session], job_id: int) -> None:
    """Set a job's cancel flag (its watchers stop its running tasks within a poll or two)."""
    def work(session: Session) -> None:
        session.execute(update(Job).where(Job.id == job_id).values(cancel_requested=True))

    with session_factory() as session:
        run_write(session, work)


def cancel_requested(session_factory: sessionmaker[Session], job_id: int) -> bool:
    with session_factory() as session:
        return bool(session.scalar(select(Job.cancel_requested).where(Job.id == job_id)))


def _write_progress(session_factory: sessionmaker[Session], ctx: TaskContext, task_id: int,
                    progress: tuple[float, str] | None, lines: list[str]) -> None:
    def work(session: Session) -> None:
        values: dict[str, Any] = {"heartbeat_at": utcnow()}
        if progress is not None:
            values |= {"progress": progress[0], "progress_text": progress[1]}
        # Every running task of this worker in this job beats (a foreground run claims them all).
        session.execute(update(JobTask).where(JobTask.job_id == ctx.job_id, JobTask.worker == ctx.worker,
                                              JobTask.status == "running").values(heartbeat_at=values["heartbeat_at"]))
        session.execute(update(JobTask).where(JobTask.id == task_id).values(**values))
        job_values: dict[str, Any] = {"progress": _mean_progress(ctx.job_id)}
        if progress is not None and progress[1]:
            job_values["progress_text"] = f"{ctx.key}: {progress[1]}"[:500]
        if lines:
            job_values["log"] = Job.log + "".join(line + "\n" for line in lines)
        session.execute(update(Job).where(Job.id == ctx.job_id).values(**job_values))

    with session_factory() as session:
        run_write(session, work)


def _mean_progress(job_id: int) -> Any:
    return (select(func.coalesce(func.avg(JobTask.progress), 0.0)).where(JobTask.job_id == job_id)
            .scalar_subquery())


def _finish_task(session_factory: sessionmaker[Session], ctx: TaskContext, task_id: int, worker: str,
                 status: str, result: dict[str, Any] | None, error: str | None) -> None:
    _, lines = ctx.take_updates()

    def work(session: Session) -> None:
        values: dict[str, Any] = {"status": status, "result": result, "error": error, "finished_at": utcnow()}
        if status == "succeeded":
            values["progress"] = 1.0
        done = session.execute(update(JobTask).where(JobTask.id == task_id, JobTask.status == "running",
                                                     JobTask.worker == worker).values(**values)).rowcount
        job_values: dict[str, Any] = {"progress": _mean_progress(ctx.job_id)}
        if lines or not done:
            note = [] if done else [f"{ctx.key}: finished after it was declared dead; outcome not kept"]
            job_values["log"] = Job.log + "".join(line + "\n" for line in [*lines, *note])
        session.execute(update(Job).where(Job.id == ctx.job_id).values(**job_values))

    with session_factory() as session:
        run_write(session, work)


def conclude_if_done(session_factory: sessionmaker[Session], job_id: int) -> bool:
    """Conclude the job when no task is queued or running; True when this call concluded it."""
    unfinished = exists().where(JobTask.job_id == job_id, JobTask.status.in_(("queued", "running")))

    def elect(session: Session) -> bool:
        return bool(session.execute(
            update(Job).where(Job.id == job_id, Job.finished_at.is_(None), ~unfinished)
            .values(finished_at=utcnow())
        ).rowcount)

    with session_factory() as session:
        if not run_write(session, elect):
            return False
        job = session.get(Job, job_id)
        assert job is not None
        tasks = session.scalars(select(JobTask).where(JobTask.job_id == job_id).order_by(JobTask.position)).all()
        kind_name, parameters, cancel = job.kind, dict(job.parameters), job.cancel_requested
        results = {t.key: t.result for t in tasks if t.result is not None}
        failed = [t for t in tasks if t.status == "failed"]
        outcome = ("failed" if failed else
                   "cancelled" if cancel or any(t.status == "cancelled" for t in tasks) else "succeeded")
        error = _errors(failed)
    result: dict[str, Any] | None = None
    try:
        result = get_kind(kind_name).conclude(session_factory, parameters, results, outcome)
    except Exception as exc:
        outcome = "failed"
        error = (error + "; " if error else "") + f"concluding: {type(exc).__name__}: {' '.join(str(exc).split())}"

    def store(session: Session) -> None:
        values: dict[str, Any] = {"status": outcome, "result": result, "error": error, "finished_at": utcnow()}
        if outcome == "succeeded":
            values |= {"progress": 1.0, "progress_text": "done"}
        session.execute(update(Job).where(Job.id == job_id).values(**values))

    with session_factory() as session:
        run_write(session, store)
    return True


def _errors(failed: list[JobTask]) -> str | None:
    """The failed tasks' errors, one entry per distinct message: "p1, p2: reason"."""
    by_message: dict[str, list[str]] = {}
    for t in failed:
        by_message.setdefault(t.error or "failed", []).append(t.key)
    return "; ".join(f"{', '.join(keys)}: {message}" for message, keys in by_message.items()) or None


def abandon_queued(session: Session, job_id: int, reason: str) -> None:
    """Drop the queued tasks of a job one of whose processes died (inside a write): the job is
    failed now, with the reason, rather than finishing later on another worker's luck."""
    session.execute(update(JobTask).where(JobTask.job_id == job_id, JobTask.status == "queued")
                    .values(status="cancelled", error=f"not run: {reason}", finished_at=utcnow()))


def claim_all(session_factory: sessionmaker[Session], job_id: int, *, worker: str) -> list[TaskRef]:
    """Take every queued task of a job at once (the foreground run: one process does them all)."""
    def work(session: Session) -> list[TaskRef]:
        now = utcnow()
        rows = session.execute(select(JobTask.id, JobTask.key).where(
            JobTask.job_id == job_id, JobTask.status == "queued").order_by(JobTask.position)).all()
        session.execute(update(JobTask).where(JobTask.job_id == job_id, JobTask.status == "queued")
                        .values(status="running", worker=worker, started_at=now, heartbeat_at=now))
        session.execute(update(Job).where(Job.id == job_id, Job.status == "queued")
                        .values(status="running", started_at=now))
        return [TaskRef(r[0], job_id, r[1]) for r in rows]

    with session_factory() as session:
        return run_write(session, work)


def run_foreground(session_factory: sessionmaker[Session], job_id: int, *,
                   on_task: Callable[[int, int, str], None] | None = None, on_progress: ProgressCallback | None = None) -> str:
    """Run a whole job in this process, task after task; returns the job's final status.

    `on_task(index, count, key)` is called before each task (the CLI's bar labels)."""
    worker = worker_name()
    refs = claim_all(session_factory, job_id, worker=worker)
    for i, ref in enumerate(refs):
        if on_task is not None:
            on_task(i, len(refs), ref.key)
        if cancel_requested(session_factory, job_id):
            _finish_unstarted(session_factory, ref.task_id, worker)
            continue
        execute_task(session_factory, ref.task_id, worker=worker, claimed=True, on_progress=on_progress)
    conclude_if_done(session_factory, job_id)
    return job_status(session_factory, job_id)


def _finish_unstarted(session_factory: sessionmaker[Session], task_id: int, worker: str) -> None:
    def work(session: Session) -> None:
        session.execute(update(JobTask).where(JobTask.id == task_id, JobTask.worker == worker,
                                              JobTask.status == "running")
                        .values(status="cancelled", finished_at=utcnow()))

    with session_factory() as session:
        run_write(session, work)


def job_status(session_factory: sessionmaker[Session], job_id: int) -> str:
    with session_factory() as session:
        return str(session.scalar(select(Job.status).where(Job.id == job_id)))


def finished(status: str) -> bool:
    return status in JOB_FINISHED
