"""Jobs as the platform shows and steers them: start, cancel, rerun, list, one job's view.

Starting a job writes its row and one task row per unit (`JobKind.split`) in one transaction;
then, on PostgreSQL, one procrastinate job per task is deferred (after the commit, so a worker
never sees a task that is not there). On SQLite the worker process polls for queued tasks;
`backend="foreground"` leaves the tasks to the calling process (the CLI).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any, Literal

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from app.config import Settings
from app.db import engine_of, make_session_factory, run_write
from app.errors import AppError, NotFound
from app.jobs.registry import get_kind
from app.models import JOB_FINISHED, Job, JobTask, utcnow

Backend = Literal["worker", "procrastinate", "foreground"]


class JobError(AppError):
    """A job that cannot be started, cancelled or rerun as asked."""

    status_code = 409
    title = "Job not changed"


def default_backend(settings: Settings) -> Backend:
    """Where queued work runs: the SQLite worker process, or procrastinate on PostgreSQL."""
    return "worker" if settings.is_sqlite else "procrastinate"


@dataclass(frozen=True)
class TaskView:
    key: str
    status: str
    progress: float
    progress_text: str
    worker: str | None
    error: str | None
    started_at: datetime | None
    finished_at: datetime | None


@dataclass(frozen=True)
class JobView:
    """One job as pages and `--json` show it."""

    id: int
    kind: str
    title: str
    study_id: int | None
    parameters: dict[str, Any]
    status: str
    backend: str
    progress: float
    progress_text: str
    log: str
    result: dict[str, Any] | None
    error: str | None
    started_by: str | None
    cancel_requested: bool
    rerun_of: int | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    tasks: tuple[TaskView, ...]

    @property
    def finished(self) -> bool:
        return self.status in JOB_FINISHED

    @property
    def percent(self) -> int:
        return round(100 * self.progress)

    @property
    def seconds(self) -> float | None:
        if self.started_at is None:
            return None
        end = self.finished_at or utcnow()
        return (end - self.started_at).total_seconds()

    def as_json(self, *, with_log: bool = False) -> dict[str, Any]:
        out = {
            "id": self.id, "kind": self.kind, "study_id": self.study_id, "parameters": self.parameters,
            "status": self.status, "backend": self.backend, "progress": self.progress,
            "progress_text": self.progress_text, "error": self.error, "started_by": self.started_by,
            "rerun_of": self.rerun_of, "created_at": _iso(self.created_at), "started_at": _iso(self.started_at),
            "finished_at": _iso(self.finished_at), "seconds": self.seconds, "result": self.result,
            "tasks": [{"key": t.key, "status": t.status, "progress": t.progress, "worker": t.worker,
                       "error": t.error} for t in self.tasks],
        }
        if with_log:
            out["log"] = self.log
        return out


def _iso(value: datetime | None) -> str | None:
    return None if value is None else value.isoformat(timespec="seconds")


def _view(job: Job, tasks: list[JobTask]) -> JobView:
    try:
        title = get_kind(job.kind).title
    except LookupError:
        title = job.kind
    return JobView(
        id=job.id, kind=job.kind, title=title, study_id=job.study_id, parameters=dict(job.parameters),
        status=job.status, backend=job.backend, progress=float(job.progress), progress_text=job.progress_text,
        log=job.log, result=job.result, error=job.error, started_by=job.started_by,
        cancel_requested=job.cancel_requested, rerun_of=job.rerun_of, created_at=job.created_at,
        started_at=job.started_at, finished_at=job.finished_at,
        tasks=tuple(TaskView(t.key, t.status, float(t.progress), t.progress_text, t.worker, t.error,
                             t.started_at, t.finished_at) for t in tasks))


def start_job(session: Session, settings: Settings, *, kind: str, parameters: dict[str, Any],
              study_id: int | None = None, started_by: str | None = None, backend: Backend | None = None,
              rerun_of: int | None = None) -> JobView:
    """Create a job and its tasks and hand them to `backend` (default: the database's)."""
    job_kind = get_kind(kind)
    chosen: Backend = backend or default_backend(settings)
    if study_id is None and isinstance(parameters.get("study"), str):
        from app.models import Study

        study_id = session.scalar(select(Study.id).where(Study.slug == parameters["study"]))

    def work(s: Session) -> int:
        keys = list(job_kind.split(s, parameters))
        if not keys:
            raise JobError(f"{job_kind.title}: nothing to do")
        if len(set(keys)) != len(keys):
            raise ValueError(f"job kind '{kind}' split into repeated task keys")
        job = Job(kind=kind, study_id=study_id, parameters=parameters, status="queued", backend=chosen,
                  progress=0.0, progress_text="queued", log="", started_by=started_by, cancel_requested=False,
                  rerun_of=rerun_of)
        s.add(job)
        s.flush()
        s.add_all(JobTask(job_id=job.id, key=k, position=i, status="queued", progress=0.0, progress_text="")
                  for i, k in enumerate(keys))
        return job.id

    job_id = run_write(session, work)
    if chosen == "procrastinate":
        from app.jobs.queue import defer_tasks

        defer_tasks(settings, task_ids(session, job_id))
    return get_job(session, job_id=job_id)


def task_ids(session: Session, job_id: int) -> list[int]:
    return list(session.scalars(select(JobTask.id).where(JobTask.job_id == job_id).order_by(JobTask.position)))


def get_job(session: Session, *, job_id: int) -> JobView:
    session.expire_all()
    job = session.get(Job, job_id)
    if job is None:
        raise NotFound(f"no job {job_id}")
    tasks = list(session.scalars(select(JobTask).where(JobTask.job_id == job_id).order_by(JobTask.position)))
    return _view(job, tasks)


def list_jobs(session: Session, *, study_id: int | None = None, kind: str | None = None,
              limit: int = 50) -> list[JobView]:
    """Newest first."""
    query = select(Job).order_by(Job.id.desc()).limit(limit)
    if study_id is not None:
        query = query.where(Job.study_id == study_id)
    if kind is not None:
        query = query.where(Job.kind == kind)
    jobs = list(session.scalars(query))
    if not jobs:
        return []
    tasks: dict[int, list[JobTask]] = {j.id: [] for j in jobs}
    for t in session.scalars(select(JobTask).where(JobTask.job_id.in_(tasks)).order_by(JobTask.position)):
        tasks[t.job_id].append(t)
    return [_view(j, tasks[j.id]) for j in jobs]


def cancel_job(session: Session, *, job_id: int) -> JobView:
    """Ask a job to stop: queued tasks are dropped at once, running ones stop within a second or
    two (their partial results are kept); a job with nothing running is concluded here."""
    from app.jobs.runner import conclude_if_done

    def work(s: Session) -> None:
        job = s.get(Job, job_id)
        if job is None:
            raise NotFound(f"no job {job_id}")
        if job.status in JOB_FINISHED:
            raise JobError(f"job {job_id} already {job.status}")
        job.cancel_requested = True
        s.execute(update(JobTask).where(JobTask.job_id == job_id, JobTask.status == "queued")
                  .values(status="cancelled", finished_at=utcnow()))

    run_write(session, work)
    session.commit()
    conclude_if_done(_factory_of(session), job_id)
    return get_job(session, job_id=job_id)


def rerun_job(session: Session, settings: Settings, *, job_id: int, started_by: str | None = None,
              backend: Backend | None = None) -> JobView:
    """Start a finished (failed or cancelled) job again with the same parameters, as a new job."""
    old = get_job(session, job_id=job_id)
    if not old.finished:
        raise JobError(f"job {job_id} is still {old.status}: cancel it first")
    chosen = backend or (old.backend if old.backend != "foreground" else default_backend(settings))  # type: ignore[assignment]
    return start_job(session, settings, kind=old.kind, parameters=old.parameters, study_id=old.study_id,
                     started_by=started_by or old.started_by, backend=chosen, rerun_of=old.id)


def _factory_of(session: Session) -> Any:
    """A session factory on the session's engine (the runner opens its own short sessions)."""
    return make_session_factory(engine_of(session))
