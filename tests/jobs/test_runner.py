"""The job runner on SQLite, in-process: tasks, progress, cancel with partial results, failure,
conclusion, recovery of dead tasks, and the SQLite worker process."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest

from jobs_support import stop_process, wait_for, worker_env
from sqlalchemy import update
from sqlalchemy.orm import Session, sessionmaker

from app.config import Settings
from app.db import run_write
from app.jobs.context import JobCancelled, TaskContext
from app.jobs.recovery import recover
from app.jobs.runner import execute_task, next_queued, run_foreground
from app.models import JobTask
from app.services.jobs import cancel_job, get_job, rerun_job, start_job


def _start(factory: sessionmaker[Session], settings: Settings, backend: str = "foreground", **params: object):
    with factory() as session:
        return start_job(session, settings, kind="test-sleep", parameters={"keys": ["a", "b", "c"], **params},
                         backend=backend, started_by="tester")  # type: ignore[arg-type]


def test_a_foreground_job_runs_every_task_and_concludes(factory, sqlite_settings) -> None:
    job = _start(factory, sqlite_settings, steps=4, tick=0.01)
    assert job.status == "queued" and [t.key for t in job.tasks] == ["a", "b", "c"]
    seen: list[float] = []
    status = run_foreground(factory, job.id, on_progress=lambda f, _t: seen.append(f))
    assert status == "succeeded"
    with factory() as session:
        done = get_job(session, job_id=job.id)
    assert done.progress == 1.0 and done.finished_at is not None and done.started_by == "tester"
    assert done.result == {"outcome": "succeeded", "tasks": {k: {"key": k, "worker": done.tasks[0].worker,
                                                                 "done": 4} for k in "abc"}}
    assert seen and seen[-1] == 1.0 and all(t.status == "succeeded" for t in done.tasks)


def test_a_failing_task_fails_the_job_with_its_error_and_keeps_the_others_results(factory, sqlite_settings) -> None:
    job = _start(factory, sqlite_settings, steps=2, tick=0.01, fail=["b"])
    assert run_foreground(factory, job.id) == "failed"
    with factory() as session:
        done = get_job(session, job_id=job.id)
    assert done.error == "b: ValueError: task b was told to fail"
    assert set(done.result["tasks"]) == {"a", "c"}  # type: ignore[index]
    assert "told to fail" in done.log


@pytest.mark.filterwarnings("error::pytest.PytestUnraisableExceptionWarning")
@pytest.mark.parametrize("swallow", [False, True], ids=["plain", "first-cancel-dropped"])
def test_cancel_stops_a_running_task_within_two_seconds_and_keeps_its_partial_result(
        factory, sqlite_settings, swallow: bool) -> None:
    """`swallow`: the task spins inside weakref callbacks, where CPython drops an exception (a
    garbage collection can run one at any bytecode of a search), so the first cancel is lost:
    the task must still stop within seconds, not run on to its end (20 s), and the dropped cancel
    is no error report (a traceback in the worker's log)."""
    job = _start(factory, sqlite_settings, backend="worker", steps=400, tick=0.05, swallow=swallow)
    ref = next_queued(factory, backend="worker")
    assert ref is not None and ref.key == "a"
    runner = threading.Thread(target=execute_task, args=(factory, ref.task_id), kwargs={"worker": "test:1"})
    runner.start()
    wait_for(lambda: _task(factory, ref.task_id).progress > 0.01, what="progress in the database")
    asked = time.monotonic()
    with factory() as session:
        view = cancel_job(session, job_id=job.id)
    assert view.cancel_requested and view.tasks[1].status == "cancelled"  # queued ones dropped at once
    runner.join(25)
    assert not runner.is_alive() and time.monotonic() - asked < 2.0
    with factory() as session:
        done = get_job(session, job_id=job.id)
    assert done.status == "cancelled"
    partial = done.result["tasks"]["a"]  # type: ignore[index]
    assert partial["cancelled"] is True and 0 < partial["done"] < 400


def test_a_cancel_that_lands_inside_a_compiled_kernel_is_still_a_cancel() -> None:
    """A cancel delivered while numba code runs surfaces as CPython's "returned a result with an
    exception set" SystemError (seen cancelling a generation in the browser test): it must end the
    task as cancelled, not failed. Any other SystemError is still an error."""
    ctx = TaskContext(job_id=1, key="p", worker="test:1")
    with pytest.raises(SystemError):
        with ctx.interruptible():
            raise SystemError("a genuine fault")
    with pytest.raises(JobCancelled):
        with ctx.interruptible():
            ctx._cancelled.set()  # the watcher's cancel, without its asynchronous exception
            raise SystemError("CPUDispatcher(<function _plans>) returned a result with an exception set")


def test_a_task_whose_process_died_is_failed_by_recovery_and_the_job_can_be_rerun(factory, sqlite_settings) -> None:
    job = _start(factory, sqlite_settings, backend="worker", steps=1, tick=0.01)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    import socket

    def claim(session: Session) -> None:
        session.execute(update(JobTask).where(JobTask.job_id == job.id, JobTask.key == "a")
                        .values(status="running", worker=f"{socket.gethostname()}:{dead.pid}"))

    with factory() as session:
        run_write(session, claim)
        session.execute(update(JobTask).where(JobTask.job_id == job.id, JobTask.key != "a")
                        .values(status="cancelled"))
        session.commit()
    assert recover(factory) == [job.id]
    with factory() as session:
        failed = get_job(session, job_id=job.id)
        assert failed.status == "failed"
        assert f"a: the process that ran it ({socket.gethostname()}:{dead.pid}) is gone" in (failed.error or "")
        again = rerun_job(session, sqlite_settings, job_id=job.id, backend="foreground")
    assert again.rerun_of == job.id and again.parameters == failed.parameters
    assert run_foreground(factory, again.id) == "succeeded"


def test_the_sqlite_worker_process_runs_queued_jobs(factory, sqlite_settings) -> None:
    worker = subprocess.Popen([sys.executable, "-m", "app.jobs.sqlite_worker"], env=worker_env(sqlite_settings))
    try:
        job = _start(factory, sqlite_settings, backend="worker", steps=3, tick=0.01)
        wait_for(lambda: _status(factory, job.id) == "succeeded", what="the worker to finish the job")
        with factory() as session:
            done = get_job(session, job_id=job.id)
        assert {t.worker for t in done.tasks} == {done.tasks[0].worker} and done.tasks[0].worker.endswith(
            f":{worker.pid}")
    finally:
        stop_process(worker)


def _task(factory: sessionmaker[Session], task_id: int) -> JobTask:
    with factory() as session:
        task = session.get(JobTask, task_id)
        assert task is not None
        return task


def _status(factory: sessionmaker[Session], job_id: int) -> str:
    with factory() as session:
        return get_job(session, job_id=job_id).status
