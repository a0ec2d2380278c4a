"""A plan's submit after the plan page's script stored every label: the short way
(`app.services.plan_submit`) must leave exactly what the full way leaves, send the participant
to the same next page, and leave everything unusual (a label to change, one missing, a repeat)
to the full way, which answers as always. On SQLite and PostgreSQL."""

from __future__ import annotations

import re
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine, select, text
from sqlalchemy.orm import Session
from webtest_support import Walker, import_into, plan_form, tiny_study

from app.config import Settings
from app.db_direct import DirectStatement, run_direct_write
from app.models import Assignment, Label, Participant, Plan, PlanSlot
from app.services import plan_submit

JSON = {"Accept": "application/json"}


def label_by_script(client: TestClient, page: Any, values: dict[int, int]) -> dict[str, str]:
    """Show and label each step as the plan page's script does; the submit form of those labels."""
    token, key = plan_form(page.text)
    for step, value in values.items():
        form = {"csrf": token, "plan": key, "step": str(step)}
        assert client.post(f"{page.url.path}/shown", data=form, headers=JSON).status_code == 200
        r = client.post(f"{page.url.path}/labels", data=form | {"value": str(value)}, headers=JSON)
        assert r.status_code == 200 and r.json()["saved"], r.text
    return {"csrf": token, "plan": key} | {f"label-{step}": str(value) for step, value in values.items()}


def steps_of(page: Any) -> int:
    return len(re.findall(r'class="step[ "]', page.text))


@pytest.fixture
def short_ways(monkeypatch: pytest.MonkeyPatch) -> list[str | None]:
    """What each `plan_submit.submit` call answered (None: it sent the request the full way)."""
    answers: list[str | None] = []
    real = plan_submit.submit

    def spy(*args: Any, **kwargs: Any) -> str | None:
        answers.append(real(*args, **kwargs))
        return answers[-1]

    monkeypatch.setattr(plan_submit, "submit", spy)
    return answers


def walk(client: TestClient, pid: str, *, slug: str = "tiny") -> list[str]:
    """A participant (a browser of their own) labels and submits every plan the script's way;
    where each submit sent them."""
    client = TestClient(client.app, follow_redirects=False)
    walker = Walker(client, slug=slug, pid=pid)
    page = walker.first_plan()
    went = []
    while "/plans/" in str(page.url):
        form = label_by_script(client, page, {step: step % 2 for step in range(1, steps_of(page) + 1)})
        r = client.post(page.url.path, data=form)
        assert r.status_code == 303, r.text
        went.append(r.headers["location"])
        page = walker.follow(r)
    return went


def rows_of(engine: Engine, pid: str) -> dict[str, object]:
    """What the flow stored for the participant, by plan position (ids and times left out)."""
    with Session(engine) as s:
        participant = s.scalar(select(Participant).where(Participant.external_id == pid))
        assert participant is not None
        assignments = s.scalars(select(Assignment).where(Assignment.participant_id == participant.id)
                                .order_by(Assignment.position)).all()
        slots = {slot.assignment_id: slot for slot in s.scalars(select(PlanSlot).where(
            PlanSlot.assignment_id.in_([a.id for a in assignments])))}
        return {
            "participant": (participant.stage, participant.completed_at is not None, participant.completion_code),
            "assignments": [(a.position, a.status, a.completed_at is not None) for a in assignments],
            "slots": [(slots[a.id].completed_at is not None, slots[a.id].lease_expires_at) for a in assignments],
            # Each plan's labels as `walk` posted them (the participants' plans differ).
            "labels as posted": [[(label.step, label.value, label.changes) for label in s.scalars(
                select(Label).where(Label.assignment_id == a.id).order_by(Label.step))]
                == [(k, k % 2, 0) for k in range(1, len(s.get(Plan, a.plan_id).steps) + 1)]  # type: ignore[union-attr]
                for a in assignments],
        }


def positions(engine: Engine, urls: list[str]) -> list[str]:
    """The submits' redirects with each plan address as the plan's position (ids differ per participant)."""
    def position(match: re.Match[str]) -> str:
        with Session(engine) as s:
            return f"/plans/position-{s.get(Assignment, int(match.group(1))).position}"  # type: ignore[union-attr]
    return [re.sub(r"/plans/(\d+)", position, url) for url in urls]


@pytest.mark.parametrize("questionnaire", [True, False])
def test_submits_after_the_script_stored_every_label_go_the_short_way_and_store_what_the_full_way_does(
        settings: Settings, client: TestClient, engine: Engine, short_ways: list[str | None],
        monkeypatch: pytest.MonkeyPatch, questionnaire: bool) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3, questionnaire=questionnaire))
    short = walk(client, "short")
    assert len(short_ways) == 3 and None not in short_ways  # every submit the short way
    with monkeypatch.context() as m:
        m.setattr(plan_submit, "submit", lambda *args, **kwargs: None)  # the full way for this one
        full = walk(client, "full")
    assert positions(engine, short) == positions(engine, full)
    assert short[-1] == ("/s/tiny/questionnaire" if questionnaire else "/s/tiny/done")
    stored = rows_of(engine, "short")
    assert stored == rows_of(engine, "full")
    assert stored["participant"] == (("questionnaire", False, None) if questionnaire else ("completed", True, "TINY-DONE"))
    assert stored["assignments"] == [(p, "completed", True) for p in (1, 2, 3)]
    assert stored["slots"] == [(True, None)] * 3 and stored["labels as posted"] == [True] * 3


def test_a_label_changed_in_the_submit_form_is_stored_the_full_way(
        on_first_plan: Any, client: TestClient, engine: Engine, short_ways: list[str | None]) -> None:
    walker, page, _, _ = on_first_plan
    form = label_by_script(client, page, {step: 1 for step in range(1, steps_of(page) + 1)})
    r = client.post(page.url.path, data=form | {"label-1": "0"})
    assert r.status_code == 303 and short_ways == [None]
    with Session(engine) as s:
        labels = s.execute(select(Label.step, Label.value, Label.changes).order_by(Label.step)).all()
        status = s.scalar(select(Assignment.status).where(Assignment.position == 1))
    assert [tuple(row) for row in labels] == [(1, 0, 1)] + [(k, 1, 0) for k in range(2, steps_of(page) + 1)]
    assert status == "completed"


def test_a_submit_missing_a_label_is_refused_as_before_and_changes_nothing(
        on_first_plan: Any, client: TestClient, engine: Engine, short_ways: list[str | None]) -> None:
    from test_invalid_input import snapshot

    _, page, _, _ = on_first_plan
    steps = steps_of(page)
    form = label_by_script(client, page, {step: 1 for step in range(1, steps)})  # the last one not labelled
    before = snapshot(engine)
    r = client.post(page.url.path, data=form)
    assert r.status_code == 422 and "Label every action" in r.text and f"step {steps}" in r.text
    assert short_ways == [None] and snapshot(engine) == before


def test_a_repeated_submit_goes_the_full_way_and_changes_nothing(
        on_first_plan: Any, client: TestClient, engine: Engine, short_ways: list[str | None]) -> None:
    from test_invalid_input import snapshot

    _, page, _, _ = on_first_plan
    form = label_by_script(client, page, {step: 0 for step in range(1, steps_of(page) + 1)})
    first = client.post(page.url.path, data=form)
    before = snapshot(engine)
    again = client.post(page.url.path, data=form)
    assert (first.status_code, again.status_code) == (303, 303)
    assert again.headers["location"] == first.headers["location"] and snapshot(engine) == before
    assert len(short_ways) == 1 and short_ways[0] is not None  # the repeat never reached it: the plan is not active


def test_a_direct_write_that_began_a_transaction_commits_only_what_it_finished(
        settings: Settings, client: TestClient) -> None:
    """`DirectConnection.begin`: its statements commit together when the work returns a result,
    and none of them stays when it returns None (nothing written, the full way answers) or raises."""
    import_into(settings, tiny_study())
    engine = client.app.state.db.engine  # type: ignore[attr-defined]
    count = DirectStatement(text("UPDATE studies SET assignment_seq = :n"))

    def work(n: int, outcome: str) -> Any:
        def run(c: Any) -> str | None:
            c.begin()
            c.execute(count, {"n": n})
            if outcome == "raise":
                raise RuntimeError("after the write")
            return "done" if outcome == "commit" else None
        return run

    assert run_direct_write(engine, work(7, "commit")) == "done"
    assert run_direct_write(engine, work(8, "none")) is None
    with pytest.raises(RuntimeError):
        run_direct_write(engine, work(9, "raise"))
    with engine.connect() as conn:
        assert conn.scalar(text("SELECT assignment_seq FROM studies")) == 7
