"""Balanced assignment of plans to participants, correct under concurrent arrivals.

Model: every plan of a phase has k slot rows (`plan_slots`, UNIQUE (plan_id, slot_no)). A
participant's assignment holds one slot as a lease (`lease_expires_at`), renewed by every request
the participant makes; a completed assignment holds its slot for good; a lease that expired goes
back to the pool, and the assignment whose lease was taken over becomes `lapsed` (its labels
are kept).

Why it is correct without `SELECT ... FOR UPDATE` (which SQLite lacks):
- A slot is claimed by a conditional UPDATE whose WHERE re-states that the slot is free, and the
  claim counts only if exactly one row changed. SQLite runs writers one at a time (write
  transactions start with BEGIN IMMEDIATE); PostgreSQL re-evaluates the WHERE of an UPDATE that
  waited for a concurrent writer against the committed row. Either way two claims of one slot
  cannot both succeed, so a plan never has more than k holders.
- UNIQUE (participant_id, plan_id) makes "no plan twice for one participant" a database fact;
  UNIQUE (assignment_id) on slots keeps one slot per assignment.
- A participant starts labelling through a conditional UPDATE of their own stage, so two tabs
  pressing "start" at once claim one set of plans, not two.
- Balance: each claim first bumps the study's `assignment_seq` with an UPDATE, which on
  PostgreSQL holds that row's lock until commit, so claims of one study run one after another,
  each seeing the previous one's choices (READ COMMITTED re-reads per statement); on SQLite the
  write lock already orders them. Each participant then takes the n plans with the most free
  slots (ties broken by the participant's stored seed), the greedy choice that keeps every
  plan's fill within one of the others while nobody abandons.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import and_, bindparam, func, or_, select, update
from sqlalchemy.orm import Session

from app.db import RetryTransaction
from app.models import Assignment, Participant, Plan, PlanSlot, Study, StudyVersion
from app.services.facts import VersionFacts, version_facts
from planner.study import phase_settings


@dataclass(frozen=True)
class AssignmentRules:
    """The study settings that govern assignment in one phase (`StudySettings.phase`)."""

    plans_per_participant: int
    participants_per_plan: int
    lease_minutes: int

    @classmethod
    def of(cls, version: VersionFacts | StudyVersion, phase: str, *, idle_minutes: int | None = None) -> AssignmentRules:
        """The phase's rules; `idle_minutes` (the platform's `slot_idle_minutes`) caps the lease,
        so a participant who stops showing steps gives the plans back soon."""
        s = version.phase(phase) if isinstance(version, VersionFacts) else phase_settings(version.settings, phase)
        lease = s.lease_minutes
        return cls(s.plans_per_participant, s.participants_per_plan,
                   min(lease, idle_minutes) if idle_minutes else lease)


def _slot_is_free(now: datetime):  # type: ignore[no-untyped-def]
    """SQL condition: nobody holds the slot, or its holder's lease expired before completion."""
    return or_(
        PlanSlot.assignment_id.is_(None),
        and_(PlanSlot.completed_at.is_(None), PlanSlot.lease_expires_at < now),
    )


def _free_counts(session: Session, participant: Participant, now: datetime) -> dict[int, int]:
    """Free slots of the participant's phase per plan, leaving out plans they already had: one
    aggregate query (the slots themselves are read only for the plans chosen)."""
    had = select(Assignment.plan_id).where(Assignment.participant_id == participant.id)
    rows = session.execute(
        select(PlanSlot.plan_id, func.count())
        .join(Plan, Plan.id == PlanSlot.plan_id)
        .where(
            Plan.study_version_id == participant.study_version_id,
            Plan.phase == participant.phase,
            Plan.id.not_in(had),
            _slot_is_free(now),
        )
        .group_by(PlanSlot.plan_id)
        .order_by(PlanSlot.plan_id)
    ).all()
    return {plan_id: count for plan_id, count in rows}


def _free_slots(session: Session, plan_ids: list[int], now: datetime) -> dict[int, list[tuple[int, int | None]]]:
    """(slot id, holder) of the free slots of each of `plan_ids`, lowest slot number first."""
    by_plan: dict[int, list[tuple[int, int | None]]] = {plan_id: [] for plan_id in plan_ids}
    for slot_id, plan_id, holder in session.execute(
        select(PlanSlot.id, PlanSlot.plan_id, PlanSlot.assignment_id)
        .where(PlanSlot.plan_id.in_(plan_ids), _slot_is_free(now))
        .order_by(PlanSlot.plan_id, PlanSlot.slot_no)
    ):
        by_plan[plan_id].append((slot_id, holder))
    return by_plan


def _phase_plan_count(session: Session, participant: Participant) -> int:
    return session.scalar(
        select(func.count()).select_from(Plan).where(
            Plan.study_version_id == participant.study_version_id, Plan.phase == participant.phase
        )
    ) or 0


def _serialize_study(session: Session, study_id: int) -> None:
    session.execute(update(Study).where(Study.id == study_id).values(assignment_seq=Study.assignment_seq + 1))


def _claim_slot(session: Session, slot: tuple[int, int | None], assignment: Assignment, now: datetime,
                lease: timedelta) -> bool:
    """Take `slot` (id, holder as seen) for `assignment` iff it is still exactly as we saw it and
    still free."""
    slot_id, seen_holder = slot
    holder_matches = (PlanSlot.assignment_id.is_(None) if seen_holder is None
                      else PlanSlot.assignment_id == seen_holder)
    result = session.execute(
        update(PlanSlot)
        .where(PlanSlot.id == slot_id, holder_matches, _slot_is_free(now))
        .values(assignment_id=assignment.id, lease_expires_at=now + lease)
        .execution_options(synchronize_session=False)
    )
    if result.rowcount != 1:
        return False
    if seen_holder is not None:
        session.execute(
            update(Assignment).where(Assignment.id == seen_holder, Assignment.status == "active")
            .values(status="lapsed").execution_options(synchronize_session=False)
        )
    return True


def _choose(free: dict[int, int], count: int, rng: random.Random) -> list[int]:
    """The `count` plans with the most free slots; ties in the participant's seeded order."""
    plans = list(free)
    rng.shuffle(plans)
    plans.sort(key=lambda p: free[p], reverse=True)  # stable: keeps the shuffled ties
    return plans[:count]


def _claim_plans(session: Session, participant: Participant, rules: AssignmentRules, now: datetime,
                 positions: list[int], rng: random.Random, free: dict[int, int] | None = None, *,
                 shuffle: bool = False) -> list[Assignment]:
    """Claim one new plan for each of `positions` (fewer if the pool runs dry). With `shuffle`
    the positions are dealt in the participant's seeded order: the plans were chosen for balance,
    the order they are shown in is the participant's own."""
    free = _free_counts(session, participant, now) if free is None else free
    chosen = _choose(free, len(positions), rng)
    dealt = positions[:len(chosen)]
    if shuffle:
        rng.shuffle(dealt)
    lease = timedelta(minutes=rules.lease_minutes)
    claimed = [Assignment(participant_id=participant.id, plan_id=plan_id, position=position, status="active",
                          created_at=now) for plan_id, position in zip(chosen, dealt, strict=True)]
    session.add_all(claimed)
    session.flush()
    slots = _free_slots(session, chosen, now)
    for assignment in claimed:
        # Claims of one study run one at a time (`_serialize_study`), so the first free slot is
        # taken; the others cover a lease that expired between the two reads.
        if not any(_claim_slot(session, slot, assignment, now, lease) for slot in slots[assignment.plan_id]):
            # Only a claim that bypassed the study serialization can get here; start over.
            raise RetryTransaction()
    return claimed


def start_labelling(session: Session, *, participant: Participant, now: datetime,
                    idle_minutes: int | None = None) -> bool:
    """Give a participant who read the instructions their n plans, in their seeded order.

    Returns False if this participant had already started (a second tab, a resubmitted form):
    nothing changes then. A participant for whom fewer than n distinct plans are free gets
    stage `no_places` and no plans (every participant labels the same number of plans); the
    "no places" page calls this again, so they get in once places come free.
    """
    moved = session.execute(
        update(Participant)
        .where(Participant.id == participant.id, Participant.stage.in_(("instructions", "no_places")))
        .values(stage="labelling", started_at=now)
        .execution_options(synchronize_session=False)
    )
    if moved.rowcount != 1:
        return False
    rules = _rules(session, participant, idle_minutes)
    _serialize_study(session, participant.study_id)
    wanted = min(rules.plans_per_participant, _phase_plan_count(session, participant))
    free = _free_counts(session, participant, now)
    if wanted == 0 or len(free) < wanted:
        session.execute(update(Participant).where(Participant.id == participant.id)
                        .values(stage="no_places").execution_options(synchronize_session=False))
        return True
    _claim_plans(session, participant, rules, now, list(range(1, wanted + 1)), random.Random(participant.seed),
                 free, shuffle=True)
    return True


def _rules(session: Session, participant: Participant, idle_minutes: int | None) -> AssignmentRules:
    return AssignmentRules.of(version_facts(session, participant.study_version_id), participant.phase,
                              idle_minutes=idle_minutes)


# A lease is renewed only when that moves it by more than this: a participant labelling fast
# makes several requests a second, and rewriting the same rows for each cost a write per
# request; they keep their plans at least `lease - RENEW_SLACK` after their last request.
RENEW_SLACK = timedelta(minutes=1)


@dataclass(frozen=True)
class Held:
    """One of a participant's assignments, as `refresh_leases` read it (no ORM object)."""

    id: int
    position: int
    status: str


def refresh_leases(session: Session, *, participant: Participant, now: datetime,
                   idle_minutes: int | None = None) -> list[Held]:
    """Renew the participant's leases, and give a replacement plan for each position whose
    assignment lapsed (its lease expired and the slot went to someone else), if one is free.

    Returns the participant's assignments as they are after the renewal (read after it: an
    assignment that lapsed just before shows as lapsed). Two statements when nothing lapsed."""
    if participant.stage != "labelling":
        return []
    rules = _rules(session, participant, idle_minutes)
    lease = timedelta(minutes=rules.lease_minutes)
    session.connection().execute(_RENEW, {"participant_id": participant.id, "until": now + lease,
                                          "renew_before": now + lease - min(RENEW_SLACK, lease / 2)})
    held = held_assignments(session, participant.id)
    covered = {a.position for a in held if a.status != "lapsed"}
    uncovered = sorted({a.position for a in held} - covered)
    if not uncovered:
        return held
    _serialize_study(session, participant.study_id)
    rng = random.Random(participant.seed * 1_000_003 + len(held))
    claimed = _claim_plans(session, participant, rules, now, uncovered, rng)
    return held + [Held(a.id, a.position, a.status) for a in claimed]


_ASSIGNMENTS = Assignment.__table__.c  # type: ignore[attr-defined]
_SLOTS = PlanSlot.__table__.c  # type: ignore[attr-defined]
# Table columns: plain Core statements built once, run on the session's connection (an ORM
# bulk UPDATE built per call went through the ORM's compile and cache-key work every submit).
_RENEW = (
    update(PlanSlot.__table__)
    .where(_SLOTS.assignment_id.in_(select(_ASSIGNMENTS.id).where(
        _ASSIGNMENTS.participant_id == bindparam("participant_id"), _ASSIGNMENTS.status == "active").scalar_subquery()),
        _SLOTS.completed_at.is_(None),
        or_(_SLOTS.lease_expires_at.is_(None),
            _SLOTS.lease_expires_at < bindparam("renew_before", type_=_SLOTS.lease_expires_at.type)))
    .values(lease_expires_at=bindparam("until", type_=_SLOTS.lease_expires_at.type))
)
# A submitted assignment's slot made permanent (`app.services.plan_submit` runs it too).
COMPLETE_SLOT = (
    update(PlanSlot.__table__)
    .where(_SLOTS.assignment_id == bindparam("aid"), _SLOTS.completed_at.is_(None))
    .values(completed_at=bindparam("now", type_=_SLOTS.completed_at.type), lease_expires_at=None)
)
_HELD = select(_ASSIGNMENTS.id, _ASSIGNMENTS.position, _ASSIGNMENTS.status).where(
    _ASSIGNMENTS.participant_id == bindparam("participant_id"))


def held_assignments(session: Session, participant_id: int) -> list[Held]:
    """The participant's assignments as the database has them now, as plain rows."""
    return [Held(*row) for row in session.connection().execute(_HELD, {"participant_id": participant_id})]


def assignments_of(session: Session, participant: Participant) -> list[Assignment]:
    """The participant's assignments as the database has them now."""
    return list(session.scalars(
        select(Assignment).where(Assignment.participant_id == participant.id)
        .execution_options(populate_existing=True)
    ).all())


def complete_slot(session: Session, *, assignment: Assignment, now: datetime) -> bool:
    """Make the assignment's slot permanent; False if the slot is no longer this assignment's."""
    result = session.connection().execute(COMPLETE_SLOT, {"aid": assignment.id, "now": now})
    return result.rowcount == 1


def plans_with_free_slots(session: Session, *, study_version_id: int, phase: str, now: datetime) -> int:
    """How many plans of a phase a newcomer could get a slot of now (the count `start_labelling`
    compares with the plans a participant needs)."""
    return session.scalar(
        select(func.count(func.distinct(PlanSlot.plan_id)))
        .join(Plan, Plan.id == PlanSlot.plan_id)
        .where(Plan.study_version_id == study_version_id, Plan.phase == phase, _slot_is_free(now))
    ) or 0
