"""Balanced, concurrency-safe assignment: k participants per plan, n plans per participant, no plan
twice, expired leases back in the pool. Concurrency is real: threads and processes with their
own connections against a SQLite file, and threads against a throwaway PostgreSQL database."""

from __future__ import annotations

import multiprocessing
import threading
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from datetime import datetime, timedelta

import pytest
from sqlalchemy import select
from sqlalchemy.orm import Session
from webtest_support import import_into, tiny_study

from app.config import Settings
from app.db import make_engine, make_session_factory, run_write
from app.models import Assignment, Participant, Plan, PlanSlot, Study, utcnow
from app.services import flow


@contextmanager
def session_on(settings: Settings) -> Iterator[Session]:
    """A session on an engine of its own, disposed after: each thread or process gets its own."""
    engine = make_engine(settings)
    try:
        with make_session_factory(engine)() as session:
            yield session
    finally:
        engine.dispose()


def arrive(settings: Settings, pid: str, now: datetime, barrier: threading.Barrier | None = None) -> int:
    """One participant consents and starts labelling (through the same services as the routes)."""
    with session_on(settings) as session:
        study_id = session.scalar(select(Study.id))
        participant, _ = run_write(session, lambda s: flow.consent(
            s, study_id=study_id, external_id=pid, prolific=flow.ProlificParams(pid), user_agent=None, now=now))
        if barrier is not None:
            barrier.wait(timeout=30)
        run_write(session, lambda s: flow.start(s, participant=participant, now=now))
        return participant.id


def touch(settings: Settings, pid: int, at: datetime) -> None:
    """Participant `pid` shows activity at `at`: renews their leases, or finds which lapsed."""
    with session_on(settings) as session:
        participant = session.get(Participant, pid)
        run_write(session, lambda s: flow.touch(s, participant=participant, now=at))


def _arrive_in_process(url: str, secret: str, pid: str, now_iso: str, barrier) -> None:  # type: ignore[no-untyped-def]
    settings = Settings(environment="test", database_url=url, secret_key=secret, sqlite_busy_timeout_ms=60_000)
    arrive(settings, pid, datetime.fromisoformat(now_iso), barrier)


def state(settings: Settings, now: datetime) -> dict[str, object]:
    """Who holds what, checked against the assignment invariants."""
    with session_on(settings) as s:
        slots = s.scalars(select(PlanSlot)).all()
        assignments = {a.id: a for a in s.scalars(select(Assignment))}
        participants = s.scalars(select(Participant)).all()
        plans = s.scalars(select(Plan)).all()
        holders: Counter[int] = Counter()
        for slot in slots:
            if slot.assignment_id is None:
                continue
            a = assignments[slot.assignment_id]
            live = slot.completed_at is not None or (slot.lease_expires_at is not None and slot.lease_expires_at >= now)
            if live and a.status != "lapsed":
                holders[slot.plan_id] += 1
        per_participant = {p.external_id: sorted(a.plan_id for a in assignments.values()
                                                 if a.participant_id == p.id and a.status != "lapsed")
                           for p in participants}
        for a in assignments.values():
            if a.status != "lapsed":
                assert sum(1 for slot in slots if slot.assignment_id == a.id) == 1, "assignment without its slot"
        return {"holders": {p.id: holders.get(p.id, 0) for p in plans}, "plans": per_participant,
                "stages": {p.external_id: p.stage for p in participants}}


def run_threads(target: Callable[[int], object], count: int, *, timeout: float) -> None:
    """Run `target(0..count-1)` in `count` threads at once; every one must finish, none may raise."""
    errors: list[BaseException] = []

    def guarded(i: int) -> None:
        try:
            target(i)
        except BaseException as error:  # noqa: BLE001 - surfaced below, in the test thread
            errors.append(error)

    threads = [threading.Thread(target=guarded, args=(i,)) for i in range(count)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=timeout)
    assert not any(t.is_alive() for t in threads), "a thread did not finish"
    assert not errors, errors


def check_balanced(result: dict[str, object], *, k: int, n: int, arrivals: int, plan_count: int) -> None:
    holders: dict[int, int] = result["holders"]  # type: ignore[assignment]
    plans: dict[str, list[int]] = result["plans"]  # type: ignore[assignment]
    stages: dict[str, str] = result["stages"]  # type: ignore[assignment]
    capacity = plan_count * k // n
    placed = [pid for pid, got in plans.items() if got]
    assert len(stages) == arrivals
    assert len(placed) == min(arrivals, capacity)
    for pid, got in plans.items():
        assert len(got) == len(set(got)), f"{pid} got a plan twice"
        assert len(got) in (0, n), f"{pid} got {len(got)} plans"
        assert (stages[pid] == "no_places") == (not got)
    assert max(holders.values()) <= k, "a plan was over-assigned"
    if arrivals >= capacity:
        assert set(holders.values()) == {k}, f"unbalanced: {holders}"
    else:
        assert max(holders.values()) - min(holders.values()) <= 1, f"unbalanced: {holders}"


def test_sequential_arrivals_are_balanced(settings: Settings) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    now = utcnow()
    for i in range(3):
        arrive(settings, f"p{i}", now)
    check_balanced(state(settings, now), k=2, n=3, arrivals=3, plan_count=6)
    for i in range(3, 6):
        arrive(settings, f"p{i}", now)
    check_balanced(state(settings, now), k=2, n=3, arrivals=6, plan_count=6)


def test_concurrent_threads(settings: Settings) -> None:
    import_into(settings, tiny_study(plans=10, k=4, n=5))
    now, arrivals = utcnow(), 14
    barrier = threading.Barrier(arrivals)
    run_threads(lambda i: arrive(settings, f"t{i}", now, barrier), arrivals, timeout=120)
    check_balanced(state(settings, now), k=4, n=5, arrivals=arrivals, plan_count=10)


@pytest.mark.slow
def test_concurrent_processes(settings: Settings) -> None:
    # Five processes for four places (each spawned process imports the app: about a second of CPU).
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    now, arrivals = utcnow(), 5
    ctx = multiprocessing.get_context("spawn")
    barrier = ctx.Barrier(arrivals)
    procs = [ctx.Process(target=_arrive_in_process, args=(settings.database_url, settings.secret_key, f"proc{i}",
                                                          now.isoformat(), barrier)) for i in range(arrivals)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=180)
    assert [p.exitcode for p in procs] == [0] * arrivals
    check_balanced(state(settings, now), k=2, n=3, arrivals=arrivals, plan_count=6)


def test_same_participant_starting_twice_at_once_claims_once(settings: Settings) -> None:
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    now = utcnow()
    engine = make_engine(settings)
    with make_session_factory(engine)() as session:
        study_id = session.scalar(select(Study.id))
        participant, _ = run_write(session, lambda s: flow.consent(
            s, study_id=study_id, external_id="twice", prolific=flow.ProlificParams("twice"), user_agent=None, now=now))
    barrier = threading.Barrier(6)

    def tab(_: int) -> None:
        with make_session_factory(engine)() as session:
            p = session.get(Participant, participant.id)
            barrier.wait(timeout=30)
            run_write(session, lambda s: flow.start(s, participant=p, now=now))

    run_threads(tab, 6, timeout=60)
    engine.dispose()
    result = state(settings, now)
    assert len(result["plans"]["twice"]) == 3  # type: ignore[index]


def test_expired_leases_go_back_to_the_pool(settings: Settings) -> None:
    import_into(settings, tiny_study(plans=3, k=1, n=3, lease_minutes=30))
    now = utcnow()
    arrive(settings, "leaver", now)
    arrive(settings, "too-early", now)
    assert state(settings, now)["stages"]["too-early"] == "no_places"  # type: ignore[index]
    later = now + timedelta(minutes=31)
    arrive(settings, "newcomer", later)
    result = state(settings, later)
    assert len(result["plans"]["newcomer"]) == 3  # type: ignore[index]
    assert result["plans"]["leaver"] == []  # type: ignore[index]
    assert max(result["holders"].values()) == 1  # type: ignore[union-attr]
    with session_on(settings) as s:
        leaver = s.scalar(select(Participant).where(Participant.external_id == "leaver"))
        assert {a.status for a in leaver.assignments} == {"lapsed"}


def test_activity_renews_the_lease(settings: Settings) -> None:
    import_into(settings, tiny_study(plans=3, k=1, n=3, lease_minutes=30))
    now = utcnow()
    pid = arrive(settings, "active", now)
    touch(settings, pid, now + timedelta(minutes=25))
    arrive(settings, "newcomer", now + timedelta(minutes=40))
    result = state(settings, now + timedelta(minutes=40))
    assert len(result["plans"]["active"]) == 3 and result["plans"]["newcomer"] == []  # type: ignore[index]


def test_completed_plans_are_never_taken_back(settings: Settings) -> None:
    import_into(settings, tiny_study(plans=3, k=1, n=1, lease_minutes=30))
    now = utcnow()
    pid = arrive(settings, "finisher", now)
    with session_on(settings) as session:
        p = session.get(Participant, pid)
        a = p.assignments[0]
        for step in range(1, len(a.plan.steps) + 1):
            run_write(session, lambda s, step=step: flow.record_shown(s, participant=p, assignment=a, step=step, now=now))
        labels = {k: 1 for k in range(1, len(a.plan.steps) + 1)}
        run_write(session, lambda s: flow.submit_plan(s, participant=p, assignment=a, labels=labels, now=now))
        done_plan = a.plan_id
    later = now + timedelta(days=2)
    for i in range(3):
        arrive(settings, f"late{i}", later)
    result = state(settings, later)
    assert result["plans"]["finisher"] == [done_plan]  # type: ignore[index]
    taken = [plan for pid_, got in result["plans"].items() if pid_ != "finisher" for plan in got]  # type: ignore[union-attr]
    assert done_plan not in taken and sorted(taken) == sorted(set(taken))


def test_lapsed_participant_gets_a_replacement_plan(settings: Settings) -> None:
    import_into(settings, tiny_study(plans=4, k=1, n=2, lease_minutes=30))
    now = utcnow()
    pid = arrive(settings, "slow", now)
    original = set(state(settings, now)["plans"]["slow"])  # type: ignore[index]
    later = now + timedelta(minutes=45)
    arrive(settings, "quick", later)  # all four plans have one free slot now: takes any two
    taken_from_slow = original & set(state(settings, later)["plans"]["quick"])  # type: ignore[index]
    touch(settings, pid, later)
    with session_on(settings) as session:
        statuses = Counter(a.status for a in session.scalars(select(Assignment).where(Assignment.participant_id == pid)))
    result = state(settings, later)
    assert statuses["lapsed"] == len(taken_from_slow)
    assert len(result["plans"]["slow"]) == 2  # type: ignore[index]
    assert not set(result["plans"]["slow"]) & taken_from_slow  # type: ignore[index]
    assert set(result["holders"].values()) == {1}  # type: ignore[union-attr]
