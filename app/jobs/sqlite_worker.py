"""The job worker of the embedded (SQLite) setup: one process beside the web server.

`explicable serve` starts it (`start`) and stops it on exit, so a search never runs in, or
blocks, the web process. It takes queued tasks of `worker` jobs one at a time. It watches its
parent: when the server dies (even by SIGKILL) the worker marks its running task failed with
that reason and exits, and the next server's worker starts with `recover`, so the job reads
failed either way and can be started again.

    python -m app.jobs.sqlite_worker --parent PID   (DATABASE_URL from the environment)
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from types import FrameType

from sqlalchemy import update
from sqlalchemy.orm import Session, sessionmaker

from app.db import make_engine, make_session_factory, run_write
from app.jobs.recovery import recover
from app.jobs.runner import abandon_queued, conclude_if_done, execute_task, next_queued, worker_name
from app.models import JobTask, utcnow

IDLE_SECONDS = 0.5
RECOVER_EVERY = 15.0


class _Current:
    """The task this worker runs now (read by the parent watcher and the signal handler)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.task: tuple[int, int] | None = None   # (task id, job id)


def fail_current(session_factory: sessionmaker[Session], current: _Current, worker: str, reason: str) -> None:
    """Mark the running task failed with `reason` and conclude its job (before exiting)."""
    with current.lock:
        task = current.task
    if task is None:
        return
    task_id, job_id = task

    def work(session: Session) -> None:
        session.execute(update(JobTask).where(JobTask.id == task_id, JobTask.status == "running",
                                              JobTask.worker == worker)
                        .values(status="failed", error=reason, finished_at=utcnow()))
        abandon_queued(session, job_id, reason)

    try:
        with session_factory() as session:
            run_write(session, work, attempts=3)
        conclude_if_done(session_factory, job_id)
    except Exception:  # dying anyway: recovery at the next start says why
        pass


def serve_forever(parent: int | None) -> None:
    from app.config import Settings

    engine = make_engine(Settings())
    session_factory = make_session_factory(engine)
    worker = worker_name()
    current = _Current()

    def stop(signum: int, _frame: FrameType | None) -> None:
        fail_current(session_factory, current, worker,
                     f"the server stopped ({signal.Signals(signum).name}) while it ran; start the job again")
        os._exit(0)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    if parent is not None:
        threading.Thread(target=_watch_parent, args=(parent, session_factory, current, worker),
                         name="parent-watch", daemon=True).start()
    recover(session_factory)
    last_recover = time.monotonic()
    while True:
        if time.monotonic() - last_recover > RECOVER_EVERY:
            recover(session_factory)
            last_recover = time.monotonic()
        ref = next_queued(session_factory, backend="worker")
        if ref is None:
            time.sleep(IDLE_SECONDS)
            continue
        with current.lock:
            current.task = (ref.task_id, ref.job_id)
        try:
            execute_task(session_factory, ref.task_id, worker=worker)
        finally:
            with current.lock:
                current.task = None


def _watch_parent(parent: int, session_factory: sessionmaker[Session], current: _Current, worker: str) -> None:
    while True:
        time.sleep(IDLE_SECONDS)
        if os.getppid() != parent:
            fail_current(session_factory, current, worker,
                         f"the server (pid {parent}) that started this worker died while it ran "
                         "(killed or crashed); start the job again")
            os._exit(1)


def start(database_url: str) -> subprocess.Popen[bytes]:
    """Start the worker for the server process calling this (its parent)."""
    env = dict(os.environ, DATABASE_URL=database_url)
    return subprocess.Popen([sys.executable, "-m", "app.jobs.sqlite_worker", "--parent", str(os.getpid())],
                            env=env)


def stop(process: subprocess.Popen[bytes], timeout: float = 10.0) -> None:
    """Stop the worker (SIGTERM: it marks its running task failed, then exits)."""
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parent", type=int, default=None, help="exit when this process is gone")
    args = parser.parse_args(argv)
    serve_forever(args.parent)


if __name__ == "__main__":
    main()
