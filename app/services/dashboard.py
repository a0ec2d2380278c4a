"""What the console shows: the list of studies and one study's live dashboard, as typed views.

Counts come from a handful of grouped queries (not one query per plan or participant), so the
dashboard stays cheap to poll while hundreds take part. Progress is of the study's latest
version, whose plans new participants get; a plan's "collected" are its submitted assignments
and its target is the phase's participants per plan (k).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.errors import NotFound
from app.models import (
    Assignment,
    HumanModelVersion,
    Label,
    Participant,
    Plan,
    Problem,
    StepShown,
    Study,
    StudyVersion,
    utcnow,
)
from app.services import human_models
from app.services.agreement import Alpha, nominal_alpha
from app.services.offer import study_offer
from planner.study import phase_settings

PHASES = ("train", "test")
PARTICIPANT_ROWS = 200


@dataclass(frozen=True)
class StudyRow:
    slug: str
    name: str
    version: int
    phase: str
    is_open: bool
    started: int
    finished: int
    collected: int              # submitted (plan, participant) pairs of the current phase
    target: int                 # plans of the current phase x participants per plan
    human_version: int | None
    unavailable: str | None     # why new participants are not offered the study, if they are not


@dataclass(frozen=True)
class PhaseProgress:
    phase: str
    plans: int
    target: int
    collected: int
    active: int
    started: int                # participants who began this phase
    finished: int

    @property
    def percent(self) -> int:
        return round(100 * self.collected / self.target) if self.target else 0


@dataclass(frozen=True)
class PlanProgress:
    key: str
    problem: str
    phase: str
    steps: int
    collected: int
    active: int
    target: int
    alpha: Alpha

    @property
    def percent(self) -> int:
        return min(100, round(100 * self.collected / self.target)) if self.target else 0


@dataclass(frozen=True)
class ParticipantProgress:
    pseudonym: str
    phase: str
    stage: str
    consented_at: datetime
    seconds: int                # from consent to completion, or to the last thing they did
    plans_done: int
    plans_total: int

    @property
    def duration(self) -> str:
        minutes, seconds = divmod(self.seconds, 60)
        hours, minutes = divmod(minutes, 60)
        return f"{hours} h {minutes} min" if hours else f"{minutes} min {seconds} s"

    @property
    def percent(self) -> int:
        if self.stage == "completed":
            return 100
        return round(100 * self.plans_done / self.plans_total) if self.plans_total else 0


@dataclass(frozen=True)
class Dashboard:
    slug: str
    name: str
    version: int
    phase: str
    is_open: bool
    threshold: float
    participants_per_plan: int
    plans_per_participant: int
    unavailable: str | None
    phases: tuple[PhaseProgress, ...]
    plans: tuple[PlanProgress, ...]
    participants: tuple[ParticipantProgress, ...]
    participants_total: int
    questions: tuple[human_models.QuestionTally, ...]
    answers_participants: int
    answers_excluded: int
    alpha: Alpha
    human_version: int | None


def pseudonym(participant_id: int) -> str:
    """The id a participant has in the console and in exports: stable, and not their Prolific id."""
    return f"P{participant_id:05d}"


def _latest_versions(session: Session) -> dict[int, StudyVersion]:
    newest = select(StudyVersion.study_id, func.max(StudyVersion.number).label("n")).group_by(
        StudyVersion.study_id).subquery()
    rows = session.scalars(select(StudyVersion).join(
        newest, (newest.c.study_id == StudyVersion.study_id) & (newest.c.n == StudyVersion.number)))
    return {v.study_id: v for v in rows}


def _setting(version: StudyVersion, phase: str, key: str) -> int:
    """A phase's own setting (`[settings.test]`) where the package has one, else the study's."""
    return int(getattr(phase_settings(version.settings, phase), key))


def unavailable_reason(session: Session, study: Study) -> str | None:
    """Why newcomers are not offered the study (the same answer the study link gives), or None."""
    return study_offer(session, study=study, now=utcnow()).not_offered_reason


def study_list(session: Session) -> list[StudyRow]:
    versions = _latest_versions(session)
    plan_counts = dict(((v, p), n) for v, p, n in session.execute(
        select(Plan.study_version_id, Plan.phase, func.count()).group_by(Plan.study_version_id, Plan.phase)))
    people = defaultdict(lambda: [0, 0])
    for study_id, stage, n in session.execute(select(Participant.study_id, Participant.stage, func.count())
                                              .group_by(Participant.study_id, Participant.stage)):
        if stage != "no_places":
            people[study_id][0] += n
        if stage == "completed":
            people[study_id][1] += n
    collected = dict(((v, p), n) for v, p, n in session.execute(
        select(Plan.study_version_id, Plan.phase, func.count()).join(Assignment, Assignment.plan_id == Plan.id)
        .where(Assignment.status == "completed").group_by(Plan.study_version_id, Plan.phase)))
    humans = dict(session.execute(select(HumanModelVersion.study_id,
                                         func.max(HumanModelVersion.number))
                                  .group_by(HumanModelVersion.study_id)).all())
    rows = []
    for study in session.scalars(select(Study).order_by(Study.slug)):
        version = versions.get(study.id)
        if version is None:
            continue
        plans = plan_counts.get((version.id, study.current_phase), 0)
        rows.append(StudyRow(
            slug=study.slug, name=version.name, version=version.number, phase=study.current_phase,
            is_open=study.is_open, started=people[study.id][0], finished=people[study.id][1],
            collected=collected.get((version.id, study.current_phase), 0),
            target=plans * _setting(version, study.current_phase, "participants_per_plan"),
            human_version=humans.get(study.id), unavailable=unavailable_reason(session, study)))
    return rows


def _study(session: Session, slug: str) -> tuple[Study, StudyVersion]:
    study = session.scalar(select(Study).where(Study.slug == slug))
    if study is None:
        raise NotFound(f"There is no study called {slug!r}.")
    version = _latest_versions(session).get(study.id)
    if version is None:
        raise NotFound(f"Study {slug!r} has no imported version.")
    return study, version


def dashboard(session: Session, *, slug: str) -> Dashboard:
    study, version = _study(session, slug)
    plans = session.execute(select(Plan.id, Plan.key, Problem.name, Plan.phase, Plan.steps)
                            .join(Problem, Problem.id == Plan.problem_id)
                            .where(Plan.study_version_id == version.id).order_by(Plan.phase, Plan.key)).all()
    status_counts: dict[tuple[int, str], int] = {
        (plan_id, status): n for plan_id, status, n in session.execute(
            select(Assignment.plan_id, Assignment.status, func.count())
            .join(Plan, Plan.id == Assignment.plan_id).where(Plan.study_version_id == version.id)
            .group_by(Assignment.plan_id, Assignment.status))}
    labels = session.execute(
        select(Assignment.participant_id, Assignment.plan_id, Label.step, Label.value)
        .join(Label, Label.assignment_id == Assignment.id).join(Plan, Plan.id == Assignment.plan_id)
        .where(Plan.study_version_id == version.id, Assignment.status == "completed")).all()
    by_plan: dict[int, list[tuple[str, object, int]]] = defaultdict(list)
    by_phase: dict[str, list[tuple[str, object, int]]] = defaultdict(list)
    phase_of = {p.id: p.phase for p in plans}
    for participant_id, plan_id, step, value in labels:
        item = (str(participant_id), (plan_id, step), value)
        by_plan[plan_id].append(item)
        by_phase[phase_of[plan_id]].append(item)

    plan_rows = tuple(PlanProgress(
        key=p.key, problem=p.name, phase=p.phase, steps=len(p.steps),
        collected=status_counts.get((p.id, "completed"), 0), active=status_counts.get((p.id, "active"), 0),
        target=_setting(version, p.phase, "participants_per_plan"), alpha=nominal_alpha(by_plan[p.id]),
    ) for p in plans)

    participants, total = _participants(session, study)
    phase_people: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for phase, stage, n in session.execute(select(Participant.phase, Participant.stage, func.count())
                                           .where(Participant.study_id == study.id)
                                           .group_by(Participant.phase, Participant.stage)):
        if stage != "no_places":
            phase_people[phase][0] += n
        if stage == "completed":
            phase_people[phase][1] += n
    phases = tuple(PhaseProgress(
        phase=phase, plans=sum(1 for p in plan_rows if p.phase == phase),
        target=sum(p.target for p in plan_rows if p.phase == phase),
        collected=sum(p.collected for p in plan_rows if p.phase == phase),
        active=sum(p.active for p in plan_rows if p.phase == phase),
        started=phase_people[phase][0], finished=phase_people[phase][1]) for phase in PHASES)

    tallies, counted, excluded = human_models.answer_tallies(session, study, version)
    return Dashboard(
        slug=study.slug, name=version.name, version=version.number, phase=study.current_phase,
        is_open=study.is_open, threshold=version.threshold,
        participants_per_plan=_setting(version, study.current_phase, "participants_per_plan"),
        plans_per_participant=_setting(version, study.current_phase, "plans_per_participant"),
        unavailable=unavailable_reason(session, study), phases=phases, plans=plan_rows,
        participants=participants, participants_total=total, questions=tallies, answers_participants=counted,
        answers_excluded=excluded, alpha=nominal_alpha(by_phase[study.current_phase]),
        human_version=human_models.latest_number(session, study_id=study.id),
    )


def _participants(session: Session, study: Study) -> tuple[tuple[ParticipantProgress, ...], int]:
    """The most recently arrived participants (at most PARTICIPANT_ROWS) and how many there are."""
    total = int(session.scalar(select(func.count()).select_from(Participant)
                               .where(Participant.study_id == study.id)) or 0)
    people = session.execute(select(Participant.id, Participant.phase, Participant.stage, Participant.consented_at,
                                    Participant.completed_at)
                             .where(Participant.study_id == study.id)
                             .order_by(Participant.consented_at.desc(), Participant.id.desc())
                             .limit(PARTICIPANT_ROWS)).all()
    ids = [p.id for p in people]
    if not ids:
        return (), total
    counts: dict[int, list[int]] = defaultdict(lambda: [0, 0])
    for participant_id, status, n in session.execute(
            select(Assignment.participant_id, Assignment.status, func.count())
            .where(Assignment.participant_id.in_(ids)).group_by(Assignment.participant_id, Assignment.status)):
        if status != "lapsed":
            counts[participant_id][1] += n
        if status == "completed":
            counts[participant_id][0] += n
    last_seen = dict(session.execute(
        select(Assignment.participant_id, func.max(StepShown.last_shown_at))
        .join(StepShown, StepShown.assignment_id == Assignment.id)
        .where(Assignment.participant_id.in_(ids)).group_by(Assignment.participant_id)).all())
    rows = []
    for p in people:
        end = p.completed_at or last_seen.get(p.id) or p.consented_at
        rows.append(ParticipantProgress(
            pseudonym=pseudonym(p.id), phase=p.phase, stage=p.stage, consented_at=p.consented_at,
            seconds=max(0, int((end - p.consented_at).total_seconds())),
            plans_done=counts[p.id][0], plans_total=counts[p.id][1]))
    return tuple(rows), total
