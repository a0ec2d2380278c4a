"""The console in Chromium against a real server, end to end on the car study.

An admin created with `explicable user create` logs in and watches the car study's dashboard fill
(htmx polling, no reload) while twenty participants, driven over HTTP with plain form posts,
label every plan and answer the questionnaire as the paper's Table 1 counts. The admin reviews
the aggregated M_H (q1, q2, q4, q5, q6, q8 kept; q3, q7 dropped; the diff holds the paper's two
edits), approves it, finds the version with its provenance, and downloads an export whose files
read back equal to the database. A researcher sees and exports, and every change answers 403.
Every console page passes axe-core's WCAG 2 A/AA audit.
"""

from __future__ import annotations

import csv
import io
import json
import re
import sys
import time
import zipfile
from pathlib import Path
from typing import Any

import httpx2
import pytest
from browser_support import REPO, audit, open_browser
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

sys.path.insert(0, str(REPO / "tests" / "app"))

from admin_support import table1_answers, take_part  # noqa: E402

from app.models import Assignment, HumanModelVersion, Label, Participant, Plan, QuestionnaireAnswer  # noqa: E402
from app.pilot.server import LocalServer as LiveServer  # noqa: E402
from app.pilot.server import cli  # noqa: E402
from app.services.importer import load_package  # noqa: E402

pytestmark = [pytest.mark.browser, pytest.mark.slow]

ADMIN, RESEARCHER, PASSWORD = "admin@example.org", "researcher@example.org", "browser test password"
KEPT = ["q1", "q2", "q4", "q5", "q6", "q8"]



def wait_until(page, expression: str, timeout: float = 15.0) -> None:  # type: ignore[no-untyped-def]
    """Poll `expression` in the page until it holds. (Playwright's wait_for_function evaluates its
    predicate with eval, which the site's Content-Security-Policy rightly forbids.)"""
    deadline = time.monotonic() + timeout
    while not page.evaluate(expression):
        assert time.monotonic() < deadline, f"still false after {timeout:g} s: {expression}"
        time.sleep(0.2)

def create_user(server: LiveServer, email: str, role: str) -> None:
    out = cli(server.env, "user", "create", email, "--role", role, "--password-stdin", stdin=PASSWORD + "\n",
              cwd=REPO)
    assert "account created" in out


def log_in(page, server: LiveServer, email: str) -> None:  # type: ignore[no-untyped-def]
    page.goto(f"{server.url}/admin")
    assert "/admin/login" in page.url
    audit(page, "the login page")
    page.get_by_label("Email").fill(email)
    page.get_by_label("Password").fill(PASSWORD)
    page.get_by_role("button", name="Log in").click()
    page.wait_for_url(f"{server.url}/admin")


def collected(page) -> int:  # type: ignore[no-untyped-def]
    return int(page.locator("#phases tr[data-phase=train] .collected").inner_text())


def db(server: LiveServer) -> Session:
    return Session(create_engine(server.database_url))


def test_the_admin_watches_the_car_study_fill_approves_the_model_and_exports(server: LiveServer,
                                                                            browser: Any) -> None:
    create_user(server, ADMIN, "admin")
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    log_in(page, server, ADMIN)
    audit(page, "the study list")
    assert page.locator("table.data").get_by_role("link", name="Autonomous car").count() == 1
    page.get_by_role("link", name="Autonomous car").click()
    page.wait_for_url(f"{server.url}/admin/studies/car")
    audit(page, "the car dashboard before anyone took part")
    assert collected(page) == 0
    page.evaluate("window.__sameDocument = true")

    package = load_package(REPO / "studies" / "car")
    seen = [0]
    for i in range(20):
        # Each participant is a fresh HTTP client (own cookies), posting plain forms.
        with httpx2.Client(base_url=server.url, follow_redirects=False, timeout=30) as http:
            done = take_part(http, "car", f"BROWSER{i:02d}", table1_answers(package, i))
        assert done.url.path == "/s/car/done", done.url
        if i in (4, 12):
            # The polled dashboard catches up without a reload.
            wait_until(page, "Number(document.querySelector('#phases tr[data-phase=train] .collected').textContent)"
                             f" >= {(i + 1) * 8}")
            seen.append(collected(page))
    wait_until(page, "Number(document.querySelector('#phases tr[data-phase=train] .collected').textContent) === 160")
    assert page.evaluate("window.__sameDocument") is True, "the dashboard updated in place"
    assert seen == sorted(seen) and seen[-1] >= 104 and len(set(seen)) == 3
    audit(page, "the car dashboard after twenty participants")
    # 160 submitted plans spread over the shipped plans, none over k=4; the tallies are Table 1.
    per_plan = [int(t) for t in page.locator("#plans .collected").all_inner_texts()]
    assert len(per_plan) == len(package.plans) and sum(per_plan) == 160 and max(per_plan) == 4
    assert min(per_plan) >= 3, "the least-filled plans go first"
    for qid, counts in package.reference_tally.items():
        for value, n in counts.items():
            cell = page.locator(f"#tallies tr[data-question='{qid}'][data-option='{value}'] .count")
            assert cell.inner_text() == str(n), (qid, value)
    verdicts = {qid: page.locator(f"#tallies tr[data-question='{qid}'] .verdict").get_attribute("data-kept")
                for qid in package.reference_tally}
    assert sorted(q for q, v in verdicts.items() if v == "yes") == KEPT
    assert "Krippendorff" in page.locator("#live").inner_text()

    # The M_H the answers imply, its diff, and the approval.
    page.get_by_role("link", name="Human model from the answers").click()
    page.wait_for_url(f"{server.url}/admin/studies/car/human-model")
    audit(page, "the human-model review")
    assert page.locator("#kept").inner_text() == ", ".join(KEPT)
    assert page.locator("#dropped").inner_text() == "q3, q7"
    summary = page.locator("#diff-base-summary").inner_text()
    assert "accelerate: + precondition (not (squeezingleft ?x))" in summary
    assert "slowdown: + precondition (not (squeezingright2 ?x))" in summary
    assert "- action waitatstopsign1" in summary and "+ action waitatstopsign" in summary
    assert "atstopsignaccelerate: - precondition (waiting3 ?x)" in summary
    page.locator("details summary").first.click()
    unified = page.locator("#diff-base").inner_text().splitlines()
    assert any(line.startswith("+") and "(:action waitatstopsign" in line for line in unified)
    assert any(line.startswith("-") and "(:action waitatstopsign1" in line for line in unified)
    page.get_by_role("button", name="Approve as version 1").click()
    page.wait_for_url(f"{server.url}/admin/studies/car/human-models/1")
    audit(page, "the human-model version page")
    assert page.locator("#participants-counted").inner_text() == "20"
    assert page.locator("#answers-counted").inner_text() == "160"
    assert page.locator("#version-kept").inner_text() == ", ".join(KEPT)
    assert page.locator("#approved-by").inner_text() == ADMIN
    with db(server) as s:
        version = s.scalar(select(HumanModelVersion))
        assert (version.number, version.parent_id, version.kept, version.threshold) == (1, None, KEPT, 0.7)
        assert (version.participants_counted, version.answers_counted, version.approved_by) == (20, 160, ADMIN)
        assert version.tallies == {q: dict(t) for q, t in package.reference_tally.items()}
    with page.expect_download() as pddl:
        page.locator("#download-pddl").click()
    assert Path(pddl.value.path()).read_text() == version.pddl

    # The export, downloaded from the dashboard, reads back equal to the database.
    page.goto(f"{server.url}/admin/studies/car")
    with page.expect_download() as download:
        page.locator("#export-button").click()
    files = _read_zip(Path(download.value.path()).read_bytes())
    _assert_export_equals_database(files, server)
    assert not errors, errors


def _read_zip(data: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        return {name.split("/", 1)[1]: archive.read(name) for name in archive.namelist()}


def _rows(files: dict[str, bytes], name: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(files[name].decode())))


def _assert_export_equals_database(files: dict[str, bytes], server: LiveServer) -> None:
    manifest = json.loads(files["manifest.json"])
    with db(server) as s:
        ids = {p.id: f"P{p.id:05d}" for p in s.scalars(select(Participant))}
        labels = sorted((ids[pid], key, step, value, action) for pid, key, step, value, action in s.execute(
            select(Assignment.participant_id, Assignment.plan_id, Label.step, Label.value, Label.action)
            .join(Assignment, Assignment.id == Label.assignment_id).where(Assignment.status == "completed")))
        answers = sorted((ids[a.participant_id], a.question_id, a.value)
                         for a in s.scalars(select(QuestionnaireAnswer)))
        plan_keys = dict(s.execute(select(Plan.id, Plan.key)).all())
        version = s.scalar(select(HumanModelVersion))
    exported = sorted((r["participant"], r["plan_id"], int(r["step"]), int(r["label"]), r["action"])
                      for r in _rows(files, "labels.csv"))
    assert exported == sorted((p, plan_keys[k], st, v, a) for p, k, st, v, a in labels)
    assert manifest["files"]["labels.csv"]["rows"] == len(labels) == len(exported) > 160
    assert sorted((r["participant"], r["question"], r["answer"]) for r in _rows(files, "answers.csv")) == answers
    assert len(answers) == 160 and manifest["files"]["answers.csv"]["rows"] == 160
    people = _rows(files, "participants.csv")
    assert sorted(r["participant"] for r in people) == sorted(ids.values())
    assert all(r["phase"] == "train" and r["stage"] == "completed" for r in people)
    assert len(_rows(files, "scores.csv")) == 160 == manifest["files"]["scores.csv"]["rows"]
    assert files["human-models/human-model-v1.pddl"].decode() == version.pddl
    assert _rows(files, "human_models.csv")[0]["kept"] == " ".join(KEPT)


def test_a_researcher_sees_and_exports_but_every_change_answers_403(server: LiveServer,
                                                                    playwright_driver: Any) -> None:
    create_user(server, RESEARCHER, "researcher")
    with open_browser(playwright_driver, accept_downloads=True) as context:
        page = context.new_page()
        log_in(page, server, RESEARCHER)
        assert page.get_by_role("heading", name="Import a study package").count() == 0
        page.goto(f"{server.url}/admin/studies/car")
        audit(page, "the car dashboard as a researcher")
        assert page.get_by_role("button", name="Close the study").count() == 0
        with page.expect_download() as download:
            page.locator("#export-button").click()
        assert "labels.csv" in _read_zip(Path(download.value.path()).read_bytes())
        page.goto(f"{server.url}/admin/studies/car/human-model")
        audit(page, "the human-model review as a researcher")
        assert page.get_by_role("button", name=re.compile("Approve")).count() == 0
        token = page.locator("input[name=csrf]").first.get_attribute("value")
        for path, data in (("/admin/studies/car/open", {"state": "closed"}),
                           ("/admin/studies/car/phase", {"phase": "test"}),
                           ("/admin/studies/car/human-model", {"reviewed": "0" * 64})):
            response = context.request.post(f"{server.url}{path}", form={"csrf": token, **data},
                                            max_redirects=0)
            assert response.status == 403, (path, response.status)
        response = context.request.post(f"{server.url}/admin/import", multipart={
            "csrf": token, "package": {"name": "x.zip", "mimeType": "application/zip", "buffer": b"PK"}},
            max_redirects=0)
        assert response.status == 403
        page.goto(f"{server.url}/admin/studies/car")
        assert page.locator("#open-state").inner_text() == "open" and page.locator("#phase").inner_text() == "train"
