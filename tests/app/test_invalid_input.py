"""Forged, expired and invalid forms get a clear 4xx and change nothing."""

from __future__ import annotations

import re
import time

import pytest
from db_state import table_contents
from fastapi.testclient import TestClient
from sqlalchemy import Engine, func, select
from sqlalchemy.orm import Session
from webtest_support import OnPlan, Walker, csrf_of, import_into, tiny_study

from app.config import Settings
from app.models import Assignment, Label, Participant, PlanSlot, QuestionnaireAnswer, StepShown
from app.security import issue_form_token

# Everything a participant's request could change, by the columns compared.
TABLES = (
    (Participant.id, Participant.stage),
    (Assignment.id, Assignment.status),
    (Label.id, Label.step, Label.value, Label.changes),
    (StepShown.id,),
    (QuestionnaireAnswer.id,),
    (PlanSlot.id, PlanSlot.assignment_id, PlanSlot.completed_at),
)


def snapshot(engine: Engine) -> tuple[object, ...]:
    """Everything a participant's request could change."""
    return table_contents(engine, TABLES)


@pytest.fixture
def on_plan(on_first_plan: OnPlan, client: TestClient) -> OnPlan:
    """A participant on their first plan, with step 1 shown; (walker, plan page, token, key)."""
    _, plan, token, key = on_first_plan
    assert client.post(f"{plan.url.path}/shown", data={"csrf": token, "plan": key, "step": 1}).status_code == 303
    return on_first_plan


def test_forged_token_is_refused(on_plan, client: TestClient, engine: Engine) -> None:  # type: ignore[no-untyped-def]
    _, plan, token, key = on_plan
    before = snapshot(engine)
    issued, _, mac = token.partition(".")
    for forged in ("", "garbage", f"{issued}.{mac[:-2]}xx", f"{int(issued) + 1}.{mac}"):
        r = client.post(f"{plan.url.path}/labels", data={"csrf": forged, "plan": key, "step": 1, "value": 1})
        assert r.status_code == 403, forged
        assert "did not come from your session" in r.text
    assert snapshot(engine) == before


def test_token_of_another_participant_is_refused(on_plan, settings: Settings, client: TestClient,  # type: ignore[no-untyped-def]
                                                 engine: Engine) -> None:
    _, plan, _, key = on_plan
    other = Walker(TestClient(client.app, follow_redirects=False), pid="other")
    other.follow(other.consent())
    other_page = other.client.get("/s/tiny/instructions")
    before = snapshot(engine)
    r = client.post(f"{plan.url.path}/labels",
                    data={"csrf": csrf_of(other_page.text), "plan": key, "step": 1, "value": 1})
    assert r.status_code == 403
    assert snapshot(engine) == before


def test_expired_token_is_refused(on_plan, settings: Settings, client: TestClient, engine: Engine) -> None:  # type: ignore[no-untyped-def]
    _, plan, _, key = on_plan
    with Session(engine) as s:
        session_token = s.scalar(select(Participant.session_token))
    old = issue_form_token(settings.secret_key, session_token, now=time.time() - settings.csrf_max_age_seconds - 5)
    before = snapshot(engine)
    r = client.post(f"{plan.url.path}/labels", data={"csrf": old, "plan": key, "step": 1, "value": 1})
    assert r.status_code == 403 and "expired" in r.text
    assert snapshot(engine) == before


def test_consent_form_needs_the_visitor_token(settings: Settings, client: TestClient, engine: Engine) -> None:
    import_into(settings, tiny_study())
    client.get("/s/tiny")
    r = client.post("/s/tiny/consent", data={"csrf": "1.abc", "decision": "consent"})
    assert r.status_code == 403
    fresh = TestClient(client.app, follow_redirects=False)
    page = client.get("/s/tiny")
    r = fresh.post("/s/tiny/consent", data={"csrf": csrf_of(page.text), "decision": "consent"})
    assert r.status_code == 403  # a token from another browser's visit
    with Session(engine) as s:
        assert s.scalar(select(func.count()).select_from(Participant)) == 0


def test_answering_for_another_participants_assignment(on_plan, client: TestClient, engine: Engine) -> None:  # type: ignore[no-untyped-def]
    _, plan, _, key = on_plan
    other = Walker(TestClient(client.app, follow_redirects=False), pid="intruder")
    other_plan = other.first_plan()
    before = snapshot(engine)
    token = csrf_of(other_plan.text)
    for path in ("/labels", "/shown", ""):
        r = other.client.post(f"{plan.url.path}{path}", data={"csrf": token, "plan": key, "step": 1, "value": 1,
                                                              "label-1": "1"})
        assert r.status_code == 403 and "another participant" in r.text
    assert snapshot(engine) == before


@pytest.mark.parametrize(("path", "data", "status", "message"), [
    ("/labels", {"step": 99, "value": 1}, 422, "does not exist"),
    ("/labels", {"step": 0, "value": 1}, 422, "does not exist"),
    ("/labels", {"step": 1, "value": 7}, 422, "1 (explicable) or 0"),
    ("/labels", {"step": "one", "value": 1}, 422, "step"),
    ("/labels", {"step": 1, "value": 1, "plan": "no-such-plan"}, 422, "This form is for plan"),
    ("/shown", {"step": 99}, 422, "does not exist"),
    ("", {"label-1": "1"}, 422, "Label every action"),
    ("", {"label-1": "1", "label-99": "1"}, 422, "Wrong labels"),
    ("", {"label-x": "1"}, 422, "Wrong labels"),
])
def test_invalid_plan_input(on_plan, client: TestClient, engine: Engine, path: str, data: dict[str, object],  # type: ignore[no-untyped-def]
                            status: int, message: str) -> None:
    _, plan, token, key = on_plan
    before = snapshot(engine)
    r = client.post(f"{plan.url.path}{path}", data={"csrf": token, "plan": key} | data)
    assert r.status_code == status, r.text
    assert message in r.text
    assert snapshot(engine) == before


def test_submit_with_unshown_steps_is_refused(on_plan, client: TestClient, engine: Engine) -> None:  # type: ignore[no-untyped-def]
    _, plan, token, key = on_plan
    steps = len(re.findall(r'class="step[ "]', plan.text))
    before = snapshot(engine)
    r = client.post(plan.url.path, data={"csrf": token, "plan": key} | {f"label-{k}": "1" for k in range(1, steps + 1)})
    assert r.status_code == 422 and "not shown yet" in r.text
    assert snapshot(engine) == before


def test_unknown_assignment_is_404(on_plan, client: TestClient) -> None:  # type: ignore[no-untyped-def]
    _, plan, token, key = on_plan
    r = client.post("/s/tiny/plans/999999/labels", data={"csrf": token, "plan": key, "step": 1, "value": 1})
    assert r.status_code == 404


def test_json_clients_get_json_errors(on_plan, client: TestClient) -> None:  # type: ignore[no-untyped-def]
    _, plan, token, key = on_plan
    r = client.post(f"{plan.url.path}/labels", data={"csrf": token, "plan": key, "step": 99, "value": 1},
                    headers={"Accept": "application/json"})
    assert r.status_code == 422
    assert r.json()["detail"].startswith("Step 99 does not exist")


def test_questionnaire_answers_are_validated(settings: Settings, client: TestClient, engine: Engine) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    w = Walker(client, pid="quiz")
    page = w.label_every_plan(w.first_plan())
    token = csrf_of(page.text)
    before = snapshot(engine)
    for data, message in (({"q-q1": "yes"}, "answer every question"),
                          ({"q-q1": "maybe", "q-q2": "pick"}, "not one of its answers"),
                          ({"q-q1": "yes", "q-q2": "pick", "q-q9": "yes"}, "Unknown question")):
        r = client.post("/s/tiny/questionnaire", data={"csrf": token} | data)
        assert r.status_code == 422 and message in r.text
    assert snapshot(engine) == before


def test_invalid_prolific_id_is_refused(settings: Settings, client: TestClient) -> None:
    import_into(settings, tiny_study())
    r = client.get("/s/tiny", params={"PROLIFIC_PID": "<script>"})
    assert r.status_code == 422 and "PROLIFIC_PID" in r.text


def test_questionnaire_before_plans_is_a_conflict(on_plan, client: TestClient, engine: Engine) -> None:  # type: ignore[no-untyped-def]
    _, _, token, _ = on_plan
    before = snapshot(engine)
    r = client.post("/s/tiny/questionnaire", data={"csrf": token, "q-q1": "yes", "q-q2": "pick"})
    assert r.status_code == 409
    assert snapshot(engine) == before
