"""A SIGKILL mid-flow loses nothing (issue 8: "Keep that"): a real `explicable serve` process is
killed while a participant labels; after a restart every acknowledged label and submit is in the
database and the participant resumes with the same cookie. `bench/load.py --kill-at` does the
same under load."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx2
from sqlalchemy import select
from sqlalchemy.orm import Session
from webtest_support import csrf_of, import_into, plan_form, tiny_study

from app.config import Settings
from app.db import make_engine
from app.models import Assignment, Label

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _serve(settings: Settings, port: int, log: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "DATABASE_URL": settings.database_url, "ENVIRONMENT": "test",
           "SECRET_KEY": settings.secret_key, "NEW_PARTICIPANTS_PER_ADDRESS": "0"}
    with open(log, "ab") as out:
        process = subprocess.Popen([str(BIN / "explicable"), "serve", "--port", str(port), "--no-access-log"],
                                   env=env, cwd=REPO, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            if httpx2.get(f"http://127.0.0.1:{port}/healthz", timeout=1).status_code == 200:
                return process
        except httpx2.HTTPError:
            pass
        time.sleep(0.1)
    process.kill()
    raise AssertionError(f"server did not start: {log.read_text()[-2000:]}")


def test_sigkill_mid_flow_loses_no_acknowledged_answer(settings: Settings, tmp_path: Path) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    port = _free_port()
    server = _serve(settings, port, tmp_path / "server.log")
    client = httpx2.Client(base_url=f"http://127.0.0.1:{port}", follow_redirects=True, timeout=30)
    try:
        consent = client.get("/s/tiny", params={"PROLIFIC_PID": "CRASH001"})
        instructions = client.post("/s/tiny/consent", data={"csrf": csrf_of(consent.text), "decision": "consent",
                                                            "PROLIFIC_PID": "CRASH001"})
        plan = client.post("/s/tiny/start", data={"csrf": csrf_of(instructions.text)})
        token, key = plan_form(plan.text)
        url = plan.url.path
        acknowledged = {}
        for step in (1, 2, 3):
            client.post(f"{url}/shown", data={"csrf": token, "plan": key, "step": str(step)},
                        headers={"Accept": "application/json"}).raise_for_status()
            r = client.post(f"{url}/labels", data={"csrf": token, "plan": key, "step": str(step),
                                                   "value": str(step % 2)}, headers={"Accept": "application/json"})
            assert r.json()["saved"] is True
            acknowledged[step] = step % 2
        os.killpg(server.pid, signal.SIGKILL)  # no shutdown, no flush
        server.wait()
        server = _serve(settings, port, tmp_path / "server.log")
        engine = make_engine(settings)
        with Session(engine) as s:
            assignment_id = int(url.rsplit("/", 1)[1])
            stored = dict(s.execute(select(Label.step, Label.value).where(Label.assignment_id == assignment_id)).all())
            assert stored == acknowledged
            assert s.get(Assignment, assignment_id).status == "active"
        engine.dispose()
        resumed = client.get("/s/tiny")  # same cookie: back on the same plan, labels ticked
        assert resumed.url.path == url
        assert 'name="label-1" value="1" checked' in resumed.text
    finally:
        client.close()
        if server.poll() is None:
            os.killpg(server.pid, signal.SIGTERM)
            server.wait(timeout=20)
