"""Declare dead the tasks whose process is gone, so their jobs read failed and can be rerun.

A task is dead when the process that claimed it no longer exists (same host: its pid is gone)
or when its heartbeat stopped for `stale_after` seconds (any host: a lost machine, a hung
worker). Run by every worker when it starts and then periodically, and by `explicable serve`
before it starts the SQLite worker, so "the next start" finds the job failed, with the reason.
"""

from __future__ import annotations

import os
import socket
from datetime import timedelta

from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker

from app.db import run_write
from app.jobs.runner import abandon_queued, conclude_if_done
from app.models import Job, JobTask, utcnow

#: Seconds without a heartbeat after which a task on another host counts as dead.
STALE_AFTER = 60.0


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def death_reason(worker: str | None, heartbeat_age: float | None, stale_after: float) -> str | None:
    """Why the task of `worker` is dead, or None when it may still be running."""
    host, _, pid_text = (worker or "").rpartition(":")
    if host == socket.gethostname() and pid_text.isdigit() and not pid_alive(int(pid_text)):
        return (f"the process that ran it ({worker}) is gone (server restart, kill or crash); "
                "start the job again")
    if heartbeat_age is None or heartbeat_age > stale_after:
        age = "never" if heartbeat_age is None else f"{heartbeat_age:.0f} s ago"
        return f"its worker ({worker}) stopped reporting (last heartbeat {age}); start the job again"
    return None


def recover(session_factory: sessionmaker[Session], *, stale_after: float = STALE_AFTER) -> list[int]:
    """Fail the dead tasks and conclude their jobs; returns the ids of the jobs concluded."""
    now = utcnow()
    with session_factory() as session:
        running = session.execute(select(JobTask.id, JobTask.job_id, JobTask.worker, JobTask.heartbeat_at)
                                  .where(JobTask.status == "running")).all()
        # Jobs that died while concluding (elected, never stored) also end failed.
        stuck = session.execute(select(Job.id, Job.finished_at).where(
            Job.status.in_(("queued", "running")), Job.finished_at.is_not(None))).all()
    dead: dict[int, tuple[int, str]] = {}
    for task_id, job_id, worker, beat in running:
        age = None if beat is None else (now - beat).total_seconds()
        reason = death_reason(worker, age, stale_after)
        if reason is not None:
            dead[task_id] = (job_id, reason)
    concluded: list[int] = []
    if dead:
        def work(session: Session) -> None:
            for task_id, (job_id, reason) in dead.items():
                session.execute(update(JobTask).where(JobTask.id == task_id, JobTask.status == "running")
                                .values(status="failed", error=f"{reason}", finished_at=now))
                abandon_queued(session, job_id, reason)
                session.execute(update(Job).where(Job.id == job_id).values(
                    log=Job.log + f"{now:%H:%M:%S} task {task_id} declared dead: {reason}\n"))

        with session_factory() as session:
            run_write(session, work)
        for job_id in sorted({j for j, _ in dead.values()}):
            if conclude_if_done(session_factory, job_id):
                concluded.append(job_id)
    for job_id, elected in stuck:
        if (now - elected) > timedelta(seconds=stale_after):
            def fail(session: Session, job_id: int = job_id) -> None:
                session.execute(update(Job).where(Job.id == job_id, Job.status.in_(("queued", "running")))
                                .values(status="failed", error="the process concluding it died; start it again"))

            with session_factory() as session:
                run_write(session, fail)
            concluded.append(job_id)
    return concluded
