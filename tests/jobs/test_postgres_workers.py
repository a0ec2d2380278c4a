"""The PostgreSQL path: jobs deferred to procrastinate, run by `explicable worker` processes."""

from __future__ import annotations

import subprocess
import sys

from jobs_support import factory_for, stop_process, wait_for, worker_env

from app.services.jobs import cancel_job, get_job, start_job

WORKER = [sys.executable, "-c", "from app.cli import main; main()", "worker"]


def _ready(process: subprocess.Popen[str]) -> None:
    assert process.stdout is not None
    line = process.stdout.readline()
    assert "waiting for jobs" in line, line


def test_two_workers_share_the_tasks_of_one_job(pg_settings) -> None:
    workers = [subprocess.Popen(WORKER, env=worker_env(pg_settings), stdout=subprocess.PIPE, text=True)
               for _ in range(2)]
    factory_gen = factory_for(pg_settings)
    factory = next(factory_gen)
    try:
        for w in workers:
            _ready(w)
        with factory() as session:
            job = start_job(session, pg_settings, kind="test-sleep",
                            parameters={"keys": [f"p{i}" for i in range(6)], "steps": 10, "tick": 0.08})
        assert job.backend == "procrastinate"
        wait_for(lambda: _job(factory, job.id).status == "succeeded", timeout=60, what="both workers to finish")
        done = _job(factory, job.id)
        pids = {t.worker.rsplit(":", 1)[1] for t in done.tasks if t.worker}
        assert pids == {str(w.pid) for w in workers}, [t.worker for t in done.tasks]
        assert done.progress == 1.0 and set(done.result["tasks"]) == {f"p{i}" for i in range(6)}  # type: ignore[index]

        # a cancel reaches a task running in another process
        with factory() as session:
            slow = start_job(session, pg_settings, kind="test-sleep",
                             parameters={"keys": ["x"], "steps": 500, "tick": 0.05})
        wait_for(lambda: _job(factory, slow.id).tasks[0].progress > 0.01, what="the slow task to start")
        with factory() as session:
            cancel_job(session, job_id=slow.id)
        wait_for(lambda: _job(factory, slow.id).finished, timeout=5, what="the cancel to stop the task")
        stopped = _job(factory, slow.id)
        assert stopped.status == "cancelled" and stopped.result["tasks"]["x"]["cancelled"] is True  # type: ignore[index]
    finally:
        for w in workers:
            stop_process(w)  # type: ignore[arg-type]
        next(factory_gen, None)


def _job(factory, job_id):  # type: ignore[no-untyped-def]
    with factory() as session:
        return get_job(session, job_id=job_id)
