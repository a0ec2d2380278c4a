"""The participant flow through plain form posts: consent to completion, resume, no restart,
what is stored, idempotent resubmits, and the pages' own rules (label only shown steps)."""

from __future__ import annotations

import re

from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session
from webtest_support import OnPlan, Walker, csrf_of, import_into, plan_form, tiny_study

from app.config import Settings
from app.models import Assignment, Label, Participant, PlanSlot, QuestionnaireAnswer, StepShown, Study


def count(session: Session, model: type) -> int:
    return session.scalar(select(func.count()).select_from(model)) or 0


def test_landing_names_open_studies_and_links_them(settings: Settings, client: TestClient) -> None:
    import_into(settings, tiny_study())
    page = client.get("/")
    assert page.status_code == 200
    assert "Tiny courier study" in page.text and 'href="/s/tiny"' in page.text


def test_whole_flow_stores_everything(settings: Settings, client: TestClient, engine) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    done = Walker(client, pid="P" * 24).complete()
    assert done.status_code == 200 and "TINY-DONE" in done.text
    assert "https://example.org/complete?cc=TINY-DONE" in done.text
    with Session(engine) as s:
        p = s.scalar(select(Participant))
        assert (p.external_id, p.prolific_pid, p.prolific_study_id, p.prolific_session_id) == (
            "P" * 24, "P" * 24, "study-1", "session-1")
        assert p.stage == "completed" and p.completed_at is not None and p.completion_code == "TINY-DONE"
        assignments = s.scalars(select(Assignment)).all()
        assert sorted(a.position for a in assignments) == [1, 2, 3]
        assert all(a.status == "completed" for a in assignments)
        assert len({a.plan_id for a in assignments}) == 3
        labels = s.scalars(select(Label)).all()
        assert len(labels) == sum(len(a.plan.steps) for a in assignments)
        for label in labels:
            assert label.value == 1 and label.shown_at <= label.labelled_at
        assert count(s, StepShown) == len(labels)
        answers = {a.question_id: a.value for a in s.scalars(select(QuestionnaireAnswer))}
        assert answers == {"q1": "no", "q2": "move"}
        completed_slots = s.scalars(select(PlanSlot).where(PlanSlot.completed_at.is_not(None))).all()
        assert {slot.assignment_id for slot in completed_slots} == {a.id for a in assignments}


def test_order_is_seeded_and_stored(settings: Settings, client: TestClient, engine) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    w = Walker(client, pid="seeded")
    w.follow(w.consent())
    w.start()
    with Session(engine) as s:
        p = s.scalar(select(Participant))
        assert p.seed is not None and p.started_at is not None
        positions = [a.position for a in s.scalars(select(Assignment).order_by(Assignment.position))]
        assert positions == [1, 2, 3]


def test_resume_where_left_off_and_second_tab(settings: Settings, client: TestClient) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    w = Walker(client, pid="resumer")
    first = w.first_plan()
    w.follow(w.label_and_submit(first))
    second_plan = w.current()
    assert "/plans/" in str(second_plan.url) and second_plan.url != first.url
    # A new browser (no cookies) with the same PROLIFIC_PID resumes the same plan with the
    # resume code the pages show (tests/app/test_identity.py: not with the PID alone).
    code = re.search(r'id="resume-code">([A-Z0-9-]+)<', second_plan.text).group(1)
    other = Walker(TestClient(client.app, follow_redirects=False), pid="resumer")
    resume_page = other.consent()
    assert resume_page.status_code == 200 and "resume code" in resume_page.text
    entered = other.client.post("/s/tiny/resume", data={"csrf": csrf_of(resume_page.text), "code": code.lower()})
    assert entered.status_code == 303 and entered.headers["location"] == second_plan.url.path
    # A second tab in the same browser, opening the bare link, resumes too.
    bare = client.get("/s/tiny")
    assert bare.status_code == 303 and bare.headers["location"] == second_plan.url.path


def test_finished_participant_cannot_start_again(settings: Settings, client: TestClient, engine) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    w = Walker(client, pid="finisher")
    w.complete()
    again = w.open_link()
    assert again.status_code == 303 and again.headers["location"].endswith("/done")
    fresh = Walker(TestClient(client.app, follow_redirects=False), pid="finisher")
    # Another browser with the same PID must show the resume code; consenting again creates nothing.
    again = fresh.consent()
    assert again.status_code == 200 and "resume code" in again.text
    with Session(engine) as s:
        assert count(s, Participant) == 1
        assert count(s, Assignment) == 3


def test_anonymous_participant_without_prolific_id(settings: Settings, client: TestClient, engine) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    page = Walker(client).complete()
    assert page.status_code == 200 and "TINY-DONE" in page.text
    with Session(engine) as s:
        p = s.scalar(select(Participant))
        assert p.external_id.startswith("anon-") and p.prolific_pid is None


def test_declining_consent_stores_nothing(settings: Settings, client: TestClient, engine) -> None:
    import_into(settings, tiny_study())
    page = client.get("/s/tiny", params={"PROLIFIC_PID": "decliner"})
    r = client.post("/s/tiny/consent", data={"csrf": csrf_of(page.text), "decision": "decline",
                                             "PROLIFIC_PID": "decliner"})
    assert r.status_code == 200 and "not to take part" in r.text
    with Session(engine) as s:
        assert count(s, Participant) == 0


def test_double_submitted_forms_are_idempotent(settings: Settings, client: TestClient, engine) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    w = Walker(client, pid="double")
    page = client.get("/s/tiny", params={"PROLIFIC_PID": "double"})
    consent = {"csrf": csrf_of(page.text), "decision": "consent", "PROLIFIC_PID": "double"}
    assert client.post("/s/tiny/consent", data=consent).status_code == 303
    assert client.post("/s/tiny/consent", data=consent).status_code == 303
    instructions = client.get("/s/tiny/instructions")
    start = {"csrf": csrf_of(instructions.text)}
    first, again = client.post("/s/tiny/start", data=start), client.post("/s/tiny/start", data=start)
    assert first.headers["location"] == again.headers["location"]
    plan = w.follow(first)
    submitted = w.label_and_submit(plan)
    token, key = plan_form(plan.text)
    steps = len(re.findall(r'class="step[ "]', plan.text))
    resubmit = client.post(plan.url.path, data={"csrf": token, "plan": key} | {f"label-{k}": "1" for k in range(1, steps + 1)})
    assert resubmit.status_code == 303 and resubmit.headers["location"] == submitted.headers["location"]
    label = client.post(f"{plan.url.path}/labels", data={"csrf": token, "plan": key, "step": 1, "value": 1},
                        headers={"Accept": "application/json"})
    assert label.status_code == 200 and label.json()["saved"] is True
    with Session(engine) as s:
        assert count(s, Participant) == 1
        assert count(s, Assignment) == 3
        labels = s.scalars(select(Label)).all()
        assert len(labels) == steps and all(label.changes == 0 for label in labels)


def test_label_only_after_its_step_was_shown(on_first_plan: OnPlan, client: TestClient, engine) -> None:
    _, plan, token, key = on_first_plan
    early = client.post(f"{plan.url.path}/labels", data={"csrf": token, "plan": key, "step": 2, "value": 1})
    assert early.status_code == 409 and "not been shown" in early.text
    shown = client.post(f"{plan.url.path}/shown", data={"csrf": token, "plan": key, "step": 2})
    assert shown.status_code == 303
    later = client.post(f"{plan.url.path}/labels", data={"csrf": token, "plan": key, "step": 2, "value": 0},
                        headers={"HX-Request": "true"})
    assert later.status_code == 200 and 'id="status-2"' in later.text and "Saved" in later.text
    changed = client.post(f"{plan.url.path}/labels", data={"csrf": token, "plan": key, "step": 2, "value": 1},
                          headers={"HX-Request": "true"})
    assert changed.status_code == 200
    with Session(engine) as s:
        label = s.scalar(select(Label))
        shown_row = s.scalar(select(StepShown))
        assert (label.step, label.value, label.changes) == (2, 1, 1)
        assert label.shown_at == shown_row.first_shown_at <= label.labelled_at <= label.updated_at


def test_plan_page_keeps_ticked_labels_on_reload(on_first_plan: OnPlan, client: TestClient) -> None:
    _, plan, token, key = on_first_plan
    client.post(f"{plan.url.path}/shown", data={"csrf": token, "plan": key, "step": 1})
    client.post(f"{plan.url.path}/labels", data={"csrf": token, "plan": key, "step": 1, "value": 0})
    again = client.get(plan.url.path)
    assert re.search(r'name="label-1" value="0" checked', again.text)
    assert re.search(r'<fieldset class="label-choice"\s+aria-labelledby="action-1"', again.text)  # enabled
    assert re.search(r'<fieldset class="label-choice" disabled aria-labelledby="action-2"', again.text)


def test_no_javascript_flow_saves_labels_when_showing_next_step(on_first_plan: OnPlan, client: TestClient, engine) -> None:
    _, plan, token, key = on_first_plan
    r = client.post(f"{plan.url.path}/shown", data={"csrf": token, "plan": key, "step": 1})
    assert r.status_code == 303 and r.headers["location"].endswith("?step=1#step-1")
    r = client.post(f"{plan.url.path}/shown", data={"csrf": token, "plan": key, "step": 2, "label-1": "0"})
    assert r.status_code == 303
    with Session(engine) as s:
        assert [(label.step, label.value) for label in s.scalars(select(Label))] == [(1, 0)]
    page = client.get(r.headers["location"])
    assert "Save labels and show step 3" in page.text


def test_questionnaire_only_once_in_training_phase(settings: Settings, client: TestClient, engine) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    w = Walker(client, pid="asker")
    page = w.label_every_plan(w.first_plan())
    assert page.url.path == "/s/tiny/questionnaire"
    token = csrf_of(page.text)
    data = {"csrf": token, "q-q1": "no", "q-q2": "pick"}
    first = client.post("/s/tiny/questionnaire", data=data)
    again = client.post("/s/tiny/questionnaire", data=data)
    assert first.status_code == again.status_code == 303
    changed = client.post("/s/tiny/questionnaire", data=data | {"q-q1": "yes"})
    assert changed.status_code == 409
    assert client.get("/s/tiny/questionnaire").headers["location"] == "/s/tiny/done"
    with Session(engine) as s:
        assert {(a.question_id, a.value) for a in s.scalars(select(QuestionnaireAnswer))} == {("q1", "no"), ("q2", "pick")}


def test_study_without_questionnaire_goes_straight_to_completion(settings: Settings, client: TestClient) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3, questionnaire=False))
    page = Walker(client, pid="quick").complete()
    assert page.url.path == "/s/tiny/done"


def test_unknown_study_and_page_are_404(client: TestClient) -> None:
    assert client.get("/s/nope").status_code == 404
    assert client.get("/nothing-here").status_code == 404
    assert "application/json" in client.get("/s/nope", headers={"Accept": "application/json"}).headers["content-type"]


def test_pages_without_session_redirect_to_the_study_link(settings: Settings, client: TestClient) -> None:
    import_into(settings, tiny_study())
    r = client.get("/s/tiny/instructions")
    assert r.status_code == 303 and r.headers["location"] == "/s/tiny"
    assert client.post("/s/tiny/start", data={"csrf": "x"}).status_code == 403


def test_test_phase_participants_label_test_plans_without_questionnaire(settings: Settings, client: TestClient,
                                                                         engine) -> None:
    import_into(settings, tiny_study(plans=6, test_plans=4, k=2, n=3))
    with Session(engine) as s:
        s.execute(Study.__table__.update().values(current_phase="test"))
        s.commit()
    page = Walker(client, pid="tester").complete()
    assert page.url.path == "/s/tiny/done"
    with Session(engine) as s:
        p = s.scalar(select(Participant))
        assert p.phase == "test"
        assert {a.plan.phase for a in s.scalars(select(Assignment))} == {"test"}
        assert count(s, QuestionnaireAnswer) == 0
