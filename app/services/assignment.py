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

from sqlalchemy import and_, func, or_, select, update
from sqlalchemy.orm import Session

from app.db import RetryTransaction
from app.models import Assignment, Participant, Plan, PlanSlot, Study, StudyVersion
from planner.study import phase_settings


@dataclass(frozen=True)
class AssignmentRules:
    """The study settings that govern assignment in one phase (`StudySettings.phase`)."""

    plans_per_participant: int
    participants_per_plan: int
    lease_minutes: int

    @classmethod
    def of(cls, version: StudyVersion, phase: str, *, idle_minutes: int | None = None) -> AssignmentRules:
        """The phase's rules; `idle_minutes` (the platform's `slot_idle_minutes`) caps the lease,
        so a participant who stops showing steps gives the plans back soon."""
        s = phase_settings(version.settings, phase)
        lease = s.lease_minutes
        return cls(s.plans_per_participant, s.participants_per_plan,
                   min(lease, idle_minutes) if idle_minutes else lease)


def _slot_is_free(now: datetime):  # type: ignore[no-untyped-def]
    """SQL condition: nobody holds the slot, or its holder's lease expired before completion."""
    return or_(
        PlanSlot.assignment_id.is_(None),
        and_(PlanSlot.completed_at.is_(None), PlanSlot.lease_expires_at < now),
    )


def _free_slots_by_plan(session: Session, participant: Participant, now: datetime) -> dict[int, list[PlanSlot]]:
    """Free slots of the participant's phase, per plan, leaving out plans they already had."""
    had = select(Assignment.plan_id).where(Assignment.participant_id == participant.id)
    rows = session.scalars(
        select(PlanSlot)
        .join(Plan, Plan.id == PlanSlot.plan_id)
        .where(
            Plan.study_version_id == participant.study_version_id,
            Plan.phase == participant.phase,
            Plan.id.not_in(had),
            _slot_is_free(now),
        )
        .order_by(PlanSlot.plan_id, PlanSlot.slot_no)
        .execution_options(populate_existing=True)
    ).all()
    by_plan: dict[int, list[PlanSlot]] = {}
    for slot in rows:
        by_plan.setdefault(slot.plan_id, []).append(slot)
    return by_plan


def _phase_plan_count(session: Session, participant: Participant) -> int:
    return session.scalar(
        select(func.count()).select_from(Plan).where(
            Plan.study_version_id == participant.study_version_id, Plan.phase == participant.phase
        )
    ) or 0


def _serialize_study(session: Session, study_id: int) -> None:
    session.execute(update(Study).where(Study.id == study_id).values(assignment_seq=Study.assignment_seq + 1))


def _claim_slot(session: Session, slot: PlanSlot, assignment: Assignment, now: datetime, lease: timedelta) -> bool:
    """Take `slot` for `assignment` iff it is still exactly as we saw it and still free."""
    seen_holder = slot.assignment_id
    holder_matches = (PlanSlot.assignment_id.is_(None) if seen_holder is None
                      else PlanSlot.assignment_id == seen_holder)
    result = session.execute(
        update(PlanSlot)
        .where(PlanSlot.id == slot.id, holder_matches, _slot_is_free(now))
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


def _choose(by_plan: dict[int, list[PlanSlot]], count: int, rng: random.Random) -> list[int]:
    """The `count` plans with the most free slots; ties in the participant's seeded order."""
    plans = list(by_plan)
    rng.shuffle(plans)
    plans.sort(key=lambda p: len(by_plan[p]), reverse=True)  # stable: keeps the shuffled ties
    return plans[:count]


def _claim_plans(session: Session, participant: Participant, rules: AssignmentRules, now: datetime,
                 positions: list[int], rng: random.Random) -> list[Assignment]:
    """Claim one new plan for each of `positions` (fewer if the pool runs dry)."""
    by_plan = _free_slots_by_plan(session, participant, now)
    chosen = _choose(by_plan, len(positions), rng)
    lease = timedelta(minutes=rules.lease_minutes)
    claimed: list[Assignment] = []
    for plan_id, position in zip(chosen, positions, strict=False):  # fewer if the pool ran dry
        assignment = Assignment(participant_id=participant.id, plan_id=plan_id, position=position,
                                status="active", created_at=now)
        session.add(assignment)
        session.flush()
        if not any(_claim_slot(session, slot, assignment, now, lease) for slot in by_plan[plan_id]):
            # Only a claim that bypassed the study serialization can get here; start over.
            raise RetryTransaction()
        claimed.append(assignment)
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
    version = session.get(StudyVersion, participant.study_version_id)
    assert version is not None
    rules = AssignmentRules.of(version, participant.phase, idle_minutes=idle_minutes)
    _serialize_study(session, participant.study_id)
    wanted = min(rules.plans_per_participant, _phase_plan_count(session, participant))
    free_plans = len(_free_slots_by_plan(session, participant, now))
    if wanted == 0 or free_plans < wanted:
        session.execute(update(Participant).where(Participant.id == participant.id)
                        .values(stage="no_places").execution_options(synchronize_session=False))
        return True
    rng = random.Random(participant.seed)
    claimed = _claim_plans(session, participant, rules, now, list(range(1, wanted + 1)), rng)
    # The plans were chosen for balance; the order they are shown in is the participant's own.
    order = [a.position for a in claimed]
    rng.shuffle(order)
    for assignment, position in zip(claimed, order, strict=True):
        assignment.position = position
    session.flush()
    return True


def refresh_leases(session: Session, *, participant: Participant, now: datetime,
                   idle_minutes: int | None = None) -> None:
    """Renew the participant's leases, and give a replacement plan for each position whose
    assignment lapsed (its lease expired and the slot went to someone else), if one is free."""
    if participant.stage != "labelling":
        return
    version = session.get(StudyVersion, participant.study_version_id)
    assert version is not None
    rules = AssignmentRules.of(version, participant.phase, idle_minutes=idle_minutes)
    assignments = session.scalars(
        select(Assignment).where(Assignment.participant_id == participant.id)
        .execution_options(populate_existing=True)
    ).all()
    active = [a.id for a in assignments if a.status == "active"]
    if active:
        session.execute(
            update(PlanSlot)
            .where(PlanSlot.assignment_id.in_(active), PlanSlot.completed_at.is_(None))
            .values(lease_expires_at=now + timedelta(minutes=rules.lease_minutes))
            .execution_options(synchronize_session=False)
        )
    covered = {a.position for a in assignments if a.status != "lapsed"}
    uncovered = sorted({a.position for a in assignments} - covered)
    if not uncovered:
        return
    _serialize_study(session, participant.study_id)
    rng = random.Random(participant.seed * 1_000_003 + len(assignments))
    _claim_plans(session, participant, rules, now, uncovered, rng)


def complete_slot(session: Session, *, assignment: Assignment, now: datetime) -> bool:
    """Make the assignment's slot permanent; False if the slot is no longer this assignment's."""
    result = session.execute(
        update(PlanSlot)
        .where(PlanSlot.assignment_id == assignment.id, PlanSlot.completed_at.is_(None))
        .values(completed_at=now, lease_expires_at=None)
        .execution_options(synchronize_session=False)
    )
    return result.rowcount == 1


def plans_with_free_slots(session: Session, *, study_version_id: int, phase: str, now: datetime) -> int:
    """How many plans of a phase a newcomer could get a slot of now (the count `start_labelling`
    compares with the plans a participant needs)."""
    return session.scalar(
        select(func.count(func.distinct(PlanSlot.plan_id)))
        .join(Plan, Plan.id == PlanSlot.plan_id)
        .where(Plan.study_version_id == study_version_id, Plan.phase == phase, _slot_is_free(now))
    ) or 0
