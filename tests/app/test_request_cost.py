"""What the requests a participant makes for every step ("shown", label) cost the database: they
are about 85% of a launch's requests, and their statements were most of the server's CPU (issue 8,
goal (a)). The usual case takes one statement once the server process knows the participant
(two before), plus BEGIN IMMEDIATE and COMMIT on SQLite (PostgreSQL runs it in autocommit: one
round trip); a lease due for renewal, another participant's plan or a submitted one still go
the full way. What is counted is what reaches the database driver (SQLite's trace of
the statements it runs, libpq's trace of PostgreSQL's answers), whichever way the app sends it."""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import timedelta

from fastapi.testclient import TestClient
from sqlalchemy import event, select, update
from sqlalchemy.orm import Session
from webtest_support import OnPlan, without_form_token

from app.clock import utcnow
from app.config import Settings
from app.models import Label, PlanSlot, StepShown
from app.services import facts

JSON = {"Accept": "application/json"}
TRANSACTION = {"BEGIN IMMEDIATE", "COMMIT", "ROLLBACK"}


@contextmanager
def statements(client: TestClient) -> Iterator[list[str]]:
    """The statements (SQLite) or round trips (PostgreSQL, one per answer the server completes)
    of the app's request engine while the block runs, BEGIN and COMMIT left out."""
    engine = client.app.state.db.engine  # type: ignore[attr-defined]
    sent: list[str] = []
    trace = tempfile.TemporaryFile()
    traced: list[object] = []

    def on_checkout(dbapi_connection, _record, _proxy):  # type: ignore[no-untyped-def]
        traced.append(dbapi_connection)
        if engine.dialect.name == "sqlite":
            dbapi_connection.set_trace_callback(lambda sql: sent.append(sql) if sql not in TRANSACTION else None)
        else:
            import psycopg

            dbapi_connection.pgconn.trace(trace.fileno())
            dbapi_connection.pgconn.set_trace_flags(psycopg.pq.Trace.SUPPRESS_TIMESTAMPS)

    def on_checkin(dbapi_connection, _record):  # type: ignore[no-untyped-def]
        if engine.dialect.name == "sqlite":
            dbapi_connection.set_trace_callback(None)
        else:
            dbapi_connection.pgconn.untrace()

    event.listen(engine, "checkout", on_checkout)
    event.listen(engine, "checkin", on_checkin)
    try:
        yield sent
    finally:
        event.remove(engine, "checkout", on_checkout)
        event.remove(engine, "checkin", on_checkin)
        trace.seek(0)
        sent += [line for line in trace.read().decode().splitlines() if "\tReadyForQuery" in line]
        trace.close()
    assert traced, "no connection was used"


def test_shown_and_label_take_one_statement_each_once_the_participant_is_known(
        on_first_plan: OnPlan, client: TestClient, engine) -> None:  # type: ignore[no-untyped-def]
    _, plan, token, key = on_first_plan
    form = {"csrf": token, "plan": key}
    # The first: the participant's assignments read (the process remembers what never changes),
    # then the full way, which loads the plan.
    client.post(f"{plan.url.path}/shown", data=form | {"step": "1"}, headers=JSON)
    with statements(client) as sent:  # from now on their checks and the write in one statement
        assert client.post(f"{plan.url.path}/shown", data=form | {"step": "2"}, headers=JSON).status_code == 200
    assert len(sent) == 1, sent
    with statements(client) as sent:
        r = client.post(f"{plan.url.path}/labels", data=form | {"step": "2", "value": "1"}, headers=JSON)
    assert r.status_code == 200 and r.json() == {"step": 2, "value": 1, "saved": True}
    assert len(sent) == 1, sent
    with Session(engine) as s:
        label = s.scalar(select(Label))
        shown = s.scalar(select(StepShown).where(StepShown.step == 2))
        assert (label.step, label.value, label.changes, label.shown_at) == (2, 1, 0, shown.first_shown_at)


def test_the_server_remembers_a_bounded_number_of_participants_and_a_forgotten_one_still_labels(
        on_first_plan: OnPlan, client: TestClient, engine, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    _, plan, token, key = on_first_plan
    form = {"csrf": token, "plan": key}
    monkeypatch.setattr(facts, "MAX_REMEMBERED", 2)
    client.post(f"{plan.url.path}/shown", data=form | {"step": "1"}, headers=JSON)  # remembered (2 entries)
    app_engine = client.app.state.engine  # type: ignore[attr-defined]
    for n in range(2):  # two other entries push this participant's out
        facts.remember(app_engine, ("someone", n), n)
    with statements(client) as sent:  # forgotten: read again, then the write
        r = client.post(f"{plan.url.path}/labels", data=form | {"step": "1", "value": "0"}, headers=JSON)
    assert r.status_code == 200 and r.json()["saved"] and len(sent) == 2, sent
    assert len(facts._REMEMBERED[app_engine]) == 2
    with statements(client) as sent:  # and remembered again
        r = client.post(f"{plan.url.path}/labels", data=form | {"step": "1", "value": "1"}, headers=JSON)
    assert r.status_code == 200 and r.json() == {"step": 1, "value": 1, "saved": True} and len(sent) == 1, sent
    with Session(engine) as s:
        assert [(x.step, x.value, x.changes) for x in s.scalars(select(Label))] == [(1, 1, 1)]


def test_a_known_participant_writing_to_someone_elses_plan_is_refused_and_nothing_changes(
        on_first_plan: OnPlan, client: TestClient, engine) -> None:  # type: ignore[no-untyped-def]
    from test_invalid_input import snapshot
    from webtest_support import Walker, plan_form

    _, plan, token, key = on_first_plan
    other = Walker(TestClient(client.app, follow_redirects=False), pid="intruder")
    other_page = other.first_plan()
    other_token, other_key = plan_form(other_page.text)
    for _ in range(2):  # both known to the process, both assignments' plans too
        for client_, page, csrf, plan_key in ((client, plan, token, key), (other.client, other_page, other_token, other_key)):
            form = {"csrf": csrf, "plan": plan_key, "step": "1"}
            assert client_.post(f"{page.url.path}/shown", data=form, headers=JSON).status_code == 200
    before = snapshot(engine)
    for path, extra in (("/shown", {}), ("/labels", {"value": "1"})):
        r = other.client.post(f"{plan.url.path}{path}", data={"csrf": other_token, "plan": key, "step": "1"} | extra,
                              headers=JSON)
        assert r.status_code == 403 and "another participant" in r.json()["detail"]
    assert snapshot(engine) == before


def test_a_submitted_plan_takes_no_new_label_once_its_participant_is_known(
        on_first_plan: OnPlan, client: TestClient, engine) -> None:  # type: ignore[no-untyped-def]
    import re

    from test_invalid_input import snapshot

    _, plan, token, key = on_first_plan
    steps = len(re.findall(r'class="step[ "]', plan.text))
    form = {"csrf": token, "plan": key}
    for step in range(1, steps + 1):
        for _ in range(2):
            assert client.post(f"{plan.url.path}/shown", data=form | {"step": str(step)}, headers=JSON).status_code == 200
        assert client.post(f"{plan.url.path}/labels", data=form | {"step": str(step), "value": "1"},
                           headers=JSON).status_code == 200
    assert client.post(plan.url.path, data=form | {f"label-{k}": "1" for k in range(1, steps + 1)}).status_code == 303
    before = snapshot(engine)
    r = client.post(f"{plan.url.path}/labels", data=form | {"step": "1", "value": "0"}, headers=JSON)
    assert r.status_code == 409 and "already submitted" in r.json()["detail"]
    assert snapshot(engine) == before


def test_the_same_label_again_is_no_change_and_another_value_is_one(on_first_plan: OnPlan, client: TestClient,
                                                                    engine) -> None:
    _, plan, token, key = on_first_plan
    form = {"csrf": token, "plan": key, "step": "1"}
    client.post(f"{plan.url.path}/shown", data=form, headers=JSON)
    first_shown = client.post(f"{plan.url.path}/shown", data=form, headers=JSON)
    assert first_shown.status_code == 200
    for value in ("0", "0"):
        assert client.post(f"{plan.url.path}/labels", data=form | {"value": value}, headers=JSON).status_code == 200
    with Session(engine) as s:
        label = s.scalar(select(Label))
        assert (label.value, label.changes, label.updated_at) == (0, 0, label.labelled_at)
        assert s.scalar(select(StepShown.first_shown_at)) <= s.scalar(select(StepShown.last_shown_at))
    assert client.post(f"{plan.url.path}/labels", data=form | {"value": "1"}, headers=JSON).status_code == 200
    with Session(engine) as s:
        label = s.scalar(select(Label))
        assert (label.value, label.changes) == (1, 1) and label.updated_at >= label.labelled_at


def test_a_lease_due_for_renewal_is_renewed_by_the_next_label(on_first_plan: OnPlan, client: TestClient,
                                                             engine) -> None:
    _, plan, token, key = on_first_plan
    form = {"csrf": token, "plan": key, "step": "1"}
    client.post(f"{plan.url.path}/shown", data=form, headers=JSON)
    soon = utcnow() + timedelta(seconds=30)
    with Session(engine) as s:
        s.execute(update(PlanSlot).where(PlanSlot.assignment_id.is_not(None)).values(lease_expires_at=soon))
        s.commit()
    assert client.post(f"{plan.url.path}/labels", data=form | {"value": "1"}, headers=JSON).status_code == 200
    with Session(engine) as s:
        leases = s.scalars(select(PlanSlot.lease_expires_at).where(PlanSlot.assignment_id.is_not(None))).all()
        assert leases and all(lease > soon + timedelta(minutes=1) for lease in leases)
        assert s.scalar(select(Label.value)) == 1


def test_the_plan_page_takes_two_statements_once_its_facts_are_loaded(on_first_plan: OnPlan,
                                                                      client: TestClient) -> None:
    """The participant's own plan page, the flow's most frequent page: their assignments, then
    the plan's shown steps with their labels; no transaction around them (on PostgreSQL, no
    BEGIN and ROLLBACK round trips). The page is the one the full way renders."""
    _, plan, token, key = on_first_plan
    form = {"csrf": token, "plan": key}
    for step in ("1", "2"):
        client.post(f"{plan.url.path}/shown", data=form | {"step": step}, headers=JSON)
    client.post(f"{plan.url.path}/labels", data=form | {"step": "2", "value": "1"}, headers=JSON)
    with statements(client) as sent:
        page = client.get(plan.url.path)
    assert page.status_code == 200 and len(sent) == 2, sent
    facts._CACHES.clear()  # the full way, which loads the facts again
    full = client.get(plan.url.path)
    assert full.status_code == 200 and without_form_token(full.text) == without_form_token(page.text)
    assert 'data-step="2"' in page.text or "step-2" in page.text


def test_a_plans_submit_after_the_script_stored_its_labels_takes_a_few_statements(
        on_first_plan: OnPlan, client: TestClient, engine) -> None:  # type: ignore[no-untyped-def]
    """The submit the plan page's script makes (every label stored already): the participant's
    assignments, the plan's labels, then the completion's two guarded writes in one transaction
    (on PostgreSQL BEGIN and COMMIT are round trips: six; the full way took eleven)."""
    from test_plan_submit import label_by_script, steps_of

    _, plan, _, _ = on_first_plan
    form = label_by_script(client, plan, {step: 1 for step in range(1, steps_of(plan) + 1)})
    with statements(client) as sent:
        r = client.post(plan.url.path, data=form)
    assert r.status_code == 303 and "/plans/" in r.headers["location"]
    assert len(sent) == (4 if engine.dialect.name == "sqlite" else 6), sent
    with Session(engine) as s:
        slot = s.scalar(select(PlanSlot).where(PlanSlot.completed_at.is_not(None)))
        assert slot is not None and slot.lease_expires_at is None
