"""Participants who are not who they say, and clients that squat places (issue 8).

- a PROLIFIC_PID alone opens nobody's session, and the study link answers the same whether a
  PID exists or not; the real participant continues on a new device with their resume code;
- participants who stop showing steps give their places back after `slot_idle_minutes`, and the
  "no places" page lets a waiting participant in as soon as places are free;
- the number of new participants per client address is limited (and can be switched off).
"""

from __future__ import annotations

import re
from datetime import timedelta

from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session
from webtest_support import Walker, csrf_of, import_into, tiny_study, without_form_token

from app.config import Settings
from app.db import make_engine, make_session_factory, run_write
from app.main import create_app
from app.models import Participant, Study, utcnow
from app.services import flow


def resume_code(html: str) -> str:
    match = re.search(r'id="resume-code">([A-Z0-9-]+)<', html)
    assert match, "the page shows no resume code"
    return match.group(1)


def test_a_pid_alone_opens_no_session_and_reveals_nothing(settings: Settings, client: TestClient) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    real = Walker(client, pid="REALPID1")
    real.complete()
    stranger = TestClient(client.app, follow_redirects=False)
    known = stranger.get("/s/tiny", params={"PROLIFIC_PID": "REALPID1"})
    unknown = stranger.get("/s/tiny", params={"PROLIFIC_PID": "NOBODY99"})
    # Same status, same page (apart from the PID echoed into the form) whether the PID exists or not.
    assert known.status_code == unknown.status_code == 200
    assert without_form_token(known.text).replace("REALPID1", "X") == without_form_token(unknown.text).replace("NOBODY99", "X")
    assert "explicable_p_tiny" not in stranger.cookies
    # Consenting with the PID does not hand over the session either.
    r = stranger.post("/s/tiny/consent", data={"csrf": csrf_of(known.text), "decision": "consent",
                                               "PROLIFIC_PID": "REALPID1"})
    assert r.status_code == 200 and "resume code" in r.text and "TINY-DONE" not in r.text
    assert "explicable_p_tiny" not in stranger.cookies
    for path in ("/s/tiny/done", "/s/tiny/instructions", "/s/tiny/questionnaire"):
        page = stranger.get(path)
        assert page.status_code == 303 and page.headers["location"] == "/s/tiny", path
    wrong = stranger.post("/s/tiny/resume", data={"csrf": csrf_of(r.text), "code": "ABCD-EFGH"})
    assert wrong.status_code == 422 and "does not match" in wrong.text


def test_the_real_participant_resumes_on_a_new_device_with_the_code(settings: Settings, client: TestClient) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    w = Walker(client, pid="MOVER001")
    plan = w.first_plan()
    code = resume_code(plan.text)
    assert resume_code(w.current().text) == code  # the same code on every page
    laptop = Walker(TestClient(client.app, follow_redirects=False), pid="MOVER001")
    asked = laptop.consent()
    entered = laptop.client.post("/s/tiny/resume", data={"csrf": csrf_of(asked.text), "code": code.lower().replace("-", " ")})
    assert entered.status_code == 303 and entered.headers["location"] == plan.url.path
    assert laptop.follow(entered).status_code == 200
    # Without going through consent: the resume page of the study link works too.
    phone = TestClient(client.app, follow_redirects=False)
    form = phone.get("/s/tiny/resume")
    r = phone.post("/s/tiny/resume", data={"csrf": csrf_of(form.text), "code": code})
    assert r.status_code == 303 and r.headers["location"] == plan.url.path


def test_guessing_resume_codes_is_limited(settings: Settings, client: TestClient) -> None:
    """Wrong codes are limited per address (10 per 15 minutes), whatever the new-participant limit."""
    import_into(settings, tiny_study())
    form = client.get("/s/tiny/resume")
    statuses = [client.post("/s/tiny/resume", data={"csrf": csrf_of(form.text), "code": f"AAAA-AA{c}{c}"}).status_code
                for c in "ABCDEFGHJKMN"]
    assert statuses[:10] == [422] * 10 and statuses[10:] == [429, 429]
    r = client.post("/s/tiny/resume", data={"csrf": csrf_of(form.text), "code": "AAAA-AAAA"})
    assert r.status_code == 429 and int(r.headers["retry-after"]) > 0


def _squat(settings: Settings, count: int, at) -> None:  # type: ignore[no-untyped-def]
    """`count` anonymous clients consent and start at time `at`, then never show a step."""
    engine = make_engine(settings)
    with make_session_factory(engine)() as session:
        study_id = session.scalar(select(Study.id))
        for i in range(count):
            participant, _ = run_write(session, lambda s, i=i: flow.consent(
                s, study_id=study_id, external_id=f"anon-squatter{i}", prolific=flow.ProlificParams(),
                user_agent=None, now=at))
            run_write(session, lambda s, p=participant: flow.start(s, participant=p, now=at,
                                                                  idle_minutes=settings.slot_idle_minutes))
    engine.dispose()


def test_idle_participants_give_places_back_and_no_places_rechecks(settings: Settings) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))  # room for 4 participants
    app = create_app(settings)
    client = TestClient(app, follow_redirects=False)
    late = Walker(client, pid="LATECOMER")
    late.follow(late.consent())  # consented while places were free, reads the instructions...
    _squat(settings, 4, utcnow() - timedelta(minutes=3))  # ...meanwhile four clients take every place
    page = late.follow(late.start())
    assert page.url.path == "/s/tiny/full"
    assert "Nothing was recorded" not in page.text and "consent is recorded" in page.text
    # It checks again by itself (a script, not a timed reload, which WCAG forbids) and on a link.
    assert "js/recheck.js" in page.text and 'href="/s/tiny/full"' in page.text
    assert client.get("/s/tiny/full").status_code == 200  # still full: the squatters' leases run
    newcomer = TestClient(app, follow_redirects=False).get("/s/tiny")
    assert newcomer.status_code == 410 and "No places left" in newcomer.text
    # Time passes: the squatters have shown nothing for longer than slot_idle_minutes.
    engine = make_engine(settings)
    with Session(engine) as s, s.begin():
        from app.models import PlanSlot

        for slot in s.scalars(select(PlanSlot).where(PlanSlot.assignment_id.is_not(None))):
            slot.lease_expires_at = utcnow() - timedelta(seconds=1)
    engine.dispose()
    again = client.get("/s/tiny/full")
    assert again.status_code == 303 and "/plans/" in again.headers["location"]


def test_leases_last_slot_idle_minutes_not_the_study_lease(settings: Settings) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3, lease_minutes=30))
    started = utcnow() - timedelta(minutes=settings.slot_idle_minutes + 1)
    _squat(settings, 4, started)
    client = TestClient(create_app(settings), follow_redirects=False)
    page = Walker(client, pid="ONTIME01").first_plan()
    assert "/plans/" in page.url.path  # the squatters' places came back after slot_idle_minutes


def test_new_participants_per_address_are_limited(settings: Settings) -> None:
    import_into(settings, tiny_study(plans=6, k=4, n=3))
    limited = settings.model_copy(update={"new_participants_per_address": 2})
    app = create_app(limited)
    outcomes = []
    for i in range(3):
        w = Walker(TestClient(app, follow_redirects=False), pid=f"SAMEADDR{i}")
        outcomes.append(w.consent().status_code)
    assert outcomes == [303, 303, 429]
    engine = make_engine(settings)
    with Session(engine) as s:
        assert s.scalar(select(func.count()).select_from(Participant)) == 2
    engine.dispose()
    # Off (a lab behind one address): nobody is refused.
    open_app = create_app(settings.model_copy(update={"new_participants_per_address": 0}))
    for i in range(3):
        assert Walker(TestClient(open_app, follow_redirects=False), pid=f"LAB{i}").consent().status_code == 303
