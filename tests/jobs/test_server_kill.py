"""A server killed with SIGKILL while a generation job runs: after a restart the job reads
failed, with the reason, and a rerun completes (`explicable serve` on SQLite, its worker)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from jobs_support import stop_process, wait_for
from loop_support import import_study, insert_labels, simulated_rows

from app.config import Settings
from app.db import make_engine, make_session_factory
from app.jobs.runner import run_foreground
from app.jobs.recovery import pid_alive
from app.migrate import upgrade
from app.services import generation, retraining
from app.services.jobs import get_job, rerun_job, start_job
from app.services.model_versions import approve_model
from app.services.study_package import load_stored

SERVE = [sys.executable, "-c", "from app.cli import main; main()", "serve"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _serve(settings: Settings, port: int) -> subprocess.Popen[bytes]:
    env = dict(os.environ, DATABASE_URL=settings.database_url)
    process = subprocess.Popen([*SERVE, "--port", str(port)], env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    import httpx2

    def up() -> bool:
        try:
            return httpx2.get(f"http://127.0.0.1:{port}/healthz", timeout=1).status_code == 200
        except httpx2.HTTPError:
            return False

    wait_for(up, timeout=30, what="the server to answer")
    return process


@pytest.mark.slow
def test_sigkill_while_generating_fails_the_job_and_a_rerun_completes(tmp_path: Path) -> None:
    settings = Settings(environment="test", database_url=f"sqlite:///{tmp_path / 'kill.db'}",
                        secret_key="test-secret-" + "x" * 40)
    upgrade(settings)
    engine = make_engine(settings)
    factory = make_session_factory(engine)
    import_study(factory)
    insert_labels(factory, "car", simulated_rows(participants=2))
    with factory() as session:
        model = start_job(session, settings, kind="retrain", backend="foreground",
                          parameters=retraining.parameters(study="car", algorithm="decision_tree"))
    assert run_foreground(factory, model.id) == "succeeded"
    with factory() as session:
        approve_model(session, study_id=load_stored(session, "car").study_id, number=1, approved_by="admin")
        params = generation.parameters(session, study="car", time_limit=20)

    port = _free_port()
    server = _serve(settings, port)
    try:
        with factory() as session:
            job = start_job(session, settings, kind="generate", parameters=params)
        assert job.backend == "worker"

        wait_for(lambda: any(t.status == "running" for t in _job(factory, job.id).tasks), timeout=60, what="the server's worker to take a task")
        with factory() as session:
            worker = next(t.worker for t in get_job(session, job_id=job.id).tasks if t.status == "running")
        server.send_signal(signal.SIGKILL)
        server.wait()
        worker_pid = int(worker.rsplit(":", 1)[1])  # type: ignore[union-attr]
        wait_for(lambda: not pid_alive(worker_pid) or _zombie(worker_pid), timeout=10,
                 what="the orphaned worker to exit")
        server = _serve(settings, port)
        wait_for(lambda: _job(factory, job.id).status == "failed", timeout=20, what="the killed job to read failed")
        with factory() as session:
            failed = get_job(session, job_id=job.id)
            assert "died while it ran" in (failed.error or "") or "is gone" in (failed.error or ""), failed.error
            again = rerun_job(session, settings, job_id=job.id)
        started = time.monotonic()
        wait_for(lambda: _job(factory, again.id).finished, timeout=180, what="the rerun")
        done = _job(factory, again.id)
        assert done.status == "succeeded", done.error
        assert len(done.result["problems"]) == 13 and time.monotonic() - started < 180  # type: ignore[index]
    finally:
        stop_process(server)
        engine.dispose()


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().split(")")[-1].split()[0] == "Z"
    except OSError:
        return True


def _job(factory, job_id):  # type: ignore[no-untyped-def]
    with factory() as session:
        return get_job(session, job_id=job_id)
