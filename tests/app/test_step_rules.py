"""The two short ways of writing a step (`hot_path.target`'s Python check after a read, and
`guarded_write`'s one statement with the checks in its WHERE) are built from one list of rules,
`step_rules.RULES`. Here both decide on the same table of database states, on each database:
a participant whose stage, plan status, leases or lapsed positions differ. If one way is changed
(or a rule dropped from one of them) the table shows them disagreeing."""

from __future__ import annotations

from collections.abc import Callable
from datetime import timedelta

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine, select, update
from sqlalchemy.orm import Session
from webtest_support import OnPlan

from app.clock import utcnow
from app.db_direct import run_direct_write
from app.models import Assignment, Participant, PlanSlot
from app.services import guarded_write, hot_path, step_rules

JSON = {"Accept": "application/json"}
SOON = timedelta(seconds=30)
IDLE = 10


def _change(engine: Engine, *statements: Callable[[int, list[int]], object]) -> None:
    with Session(engine) as s:
        participant = s.scalar(select(Participant.id).where(Participant.external_id == "tester"))
        others = list(s.scalars(select(Assignment.id).where(Assignment.participant_id == participant)
                                .order_by(Assignment.position)))
        for make in statements:
            s.execute(make(participant, others))  # type: ignore[call-overload]
        s.commit()


# Each case: what is changed (the participant's first plan is the form's), whether the short way may write.
CASES: dict[str, tuple[list[Callable[[int, list[int]], object]], bool]] = {
    "as served": ([], True),
    "participant at the questionnaire": (
        [lambda p, _: update(Participant).where(Participant.id == p).values(stage="questionnaire")], False),
    "the form's plan submitted": (
        [lambda _, a: update(Assignment).where(Assignment.id == a[0]).values(status="completed")], False),
    "another plan submitted": (
        [lambda _, a: update(Assignment).where(Assignment.id == a[1]).values(status="completed")], True),
    "another plan's lease due": (
        [lambda _, a: update(PlanSlot).where(PlanSlot.assignment_id == a[1]).values(
            lease_expires_at=utcnow() + SOON)], False),
    "the form's lease without an end": (
        [lambda _, a: update(PlanSlot).where(PlanSlot.assignment_id == a[0]).values(lease_expires_at=None)], False),
    "a due lease on a completed slot": (
        [lambda _, a: update(PlanSlot).where(PlanSlot.assignment_id == a[1]).values(
            lease_expires_at=utcnow() - SOON, completed_at=utcnow())], True),
    "another plan's slot gone": (
        [lambda _, a: update(PlanSlot).where(PlanSlot.assignment_id == a[1]).values(assignment_id=None)], False),
    "a lapsed plan not replaced": (
        [lambda _, a: update(Assignment).where(Assignment.id == a[1]).values(status="lapsed")], False),
    "a lapsed plan whose position another plan covers": (
        [lambda _, a: update(Assignment).where(Assignment.id == a[1]).values(status="lapsed", position=900),
         lambda _, a: update(Assignment).where(Assignment.id == a[2]).values(position=900)], True),
}


def _both_ways(client: TestClient, on_plan: OnPlan) -> tuple[bool, bool]:
    """(the Python check lets the write through, the one statement wrote)."""
    engine = client.app.state.db.engine  # type: ignore[attr-defined]
    _, page, _, key = on_plan
    slug, assignment_id = page.url.path.split("/")[2], int(page.url.path.split("/")[-1])
    with Session(engine) as s:
        token = s.scalar(select(Participant.session_token).where(Participant.external_id == "tester"))
    now = utcnow()
    python = run_direct_write(engine, lambda c: hot_path.target(
        c, slug=slug, token=token, assignment_id=assignment_id, now=now, idle_minutes=IDLE) or False)
    sql = run_direct_write(engine, lambda c: guarded_write.record_shown(
        c, slug=slug, token=token, assignment_id=assignment_id, plan_key=key, step=1, now=now,
        idle_minutes=IDLE) or None)
    return bool(python), bool(sql)


@pytest.mark.parametrize("case", list(CASES))
def test_both_short_ways_decide_alike_from_the_one_list_of_rules(
        case: str, on_first_plan: OnPlan, client: TestClient, engine: Engine) -> None:
    _, plan, token, key = on_first_plan
    # Served once: the process now knows the participant, the plan and the study version.
    assert client.post(f"{plan.url.path}/shown", data={"csrf": token, "plan": key, "step": "1"},
                       headers=JSON).status_code == 200
    changes, allowed = CASES[case]
    _change(engine, *changes)
    assert _both_ways(client, on_first_plan) == (allowed, allowed)


def test_every_rule_is_one_the_short_ways_would_let_through_without() -> None:
    """Each rule matters: without it, some case of the table would be written wrongly (so a
    rule dropped from both ways at once is caught by the cases above)."""
    stage, status, lease, cover = (rule.condition for rule in step_rules.RULES)
    ok = {"participant": {"stage": "labelling"}, "assignment": {"id": 1, "status": "active", "position": 1}}
    live = {"id": 1, "lease_expires_at": utcnow() + timedelta(hours=1), "completed_at": None}
    siblings = [(ok["assignment"], live)]
    params = {"renew_before": utcnow()}
    assert all(rule.condition.holds({**ok, step_rules.SIBLINGS: siblings}, params) for rule in step_rules.RULES)
    assert not stage.holds({**ok, "participant": {"stage": "completed"}, step_rules.SIBLINGS: siblings}, params)
    assert not status.holds({**ok, "assignment": {**ok["assignment"], "status": "lapsed"},
                             step_rules.SIBLINGS: siblings}, params)
    assert not lease.holds({**ok, step_rules.SIBLINGS: [(ok["assignment"], {**live, "lease_expires_at": None})]},
                           params)
    lapsed = {"id": 2, "status": "lapsed", "position": 2}
    assert not cover.holds({**ok, step_rules.SIBLINGS: siblings + [(lapsed, live)]}, params)
