"""The participant's writes: consent, start, step shown, label, plan submission, questionnaire.

Each function runs inside one write transaction (the routes call them through `run_write`), reads
what it needs inside it, checks everything before changing anything, and is idempotent: running
it again with the same input changes nothing and returns the same outcome. A contradicting
repeat (changing a submitted label) is a `Conflict`; bad input an `InvalidInput`.
"""

from __future__ import annotations

import re
import secrets
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import and_, bindparam, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session
from sqlalchemy.orm.attributes import set_committed_value

from app.db import RetryTransaction
from app.errors import Conflict, InvalidInput, StudyUnavailable
from app.models import Assignment, Label, Participant, QuestionnaireAnswer, StepShown, Study, StudyVersion
from app.security import new_resume_code, new_secret
from app.services import assignment as pool
from app.services import facts
from app.services import offer
from app.services.phase import questions_in_phase

_EXTERNAL_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.:@-]{0,199}")


@dataclass(frozen=True)
class ProlificParams:
    """The query parameters Prolific appends to a study link (all optional)."""

    pid: str | None = None
    study_id: str | None = None
    session_id: str | None = None

    @classmethod
    def parse(cls, pid: str | None, study_id: str | None, session_id: str | None) -> ProlificParams:
        values = []
        for name, value in (("PROLIFIC_PID", pid), ("STUDY_ID", study_id), ("SESSION_ID", session_id)):
            value = (value or "").strip() or None
            if value is not None and not _EXTERNAL_ID.fullmatch(value):
                raise InvalidInput(f"{name} must be 1-200 letters, digits or _.:@- characters; got {value[:40]!r}")
            values.append(value)
        return cls(*values)


def flush_or_retry(session: Session) -> None:
    """Flush pending inserts; a unique-constraint race lost to a concurrent request becomes a
    `RetryTransaction` (the transaction reruns and then finds the winner's row)."""
    try:
        session.flush()
    except IntegrityError as error:
        raise RetryTransaction() from error


def latest_version(session: Session, study: Study) -> StudyVersion:
    version = offer.latest_version(session, study.id)
    if version is None:
        raise StudyUnavailable(f"Study {study.slug!r} has no content yet.")
    return version


def find_participant(session: Session, study: Study, external_id: str) -> Participant | None:
    return session.scalar(
        select(Participant).where(Participant.study_id == study.id, Participant.external_id == external_id)
    )


def consent(session: Session, *, study_id: int, external_id: str, prolific: ProlificParams,
            user_agent: str | None, now: datetime) -> tuple[Participant, bool]:
    """Create the participant who consented; (participant, True). If one with this id exists
    already, (them, False) and nothing changes: the caller decides whether the request may
    become them (an anonymous id derived from this browser's secret) or must show their resume
    code first (a PROLIFIC_PID, which anyone could type)."""
    study = session.get(Study, study_id)
    assert study is not None
    existing = find_participant(session, study, external_id)
    if existing is not None:
        return existing, False
    version = latest_version(session, study)
    offered = offer.study_offer(session, study=study, now=now)
    if offered.not_offered not in (None, "full"):
        # "full" depends on the moment: whoever consented from a page shown before the last
        # places went finds out when labelling starts, where slots are claimed.
        raise StudyUnavailable(offered.visitor_message)
    participant = Participant(
        study_id=study.id, study_version_id=version.id, external_id=external_id,
        prolific_pid=prolific.pid, prolific_study_id=prolific.study_id,
        prolific_session_id=prolific.session_id, session_token=new_secret(),
        resume_code=new_resume_code(), seed=secrets.randbelow(2**31 - 1), phase=study.current_phase,
        stage="instructions",
        user_agent=(user_agent or "")[:500] or None, consented_at=now,
    )
    session.add(participant)
    # Another request may have created this participant (or drawn this resume code) first: the
    # unique constraints decide, and the rerun returns theirs.
    flush_or_retry(session)
    return participant, True


def start(session: Session, *, participant: Participant, now: datetime, idle_minutes: int | None = None) -> None:
    """Leave the instructions (or retry from "no places"): claim the plans (idempotent; see
    `assignment.start_labelling`)."""
    session.refresh(participant)
    if participant.stage in ("instructions", "no_places"):
        pool.start_labelling(session, participant=participant, now=now, idle_minutes=idle_minutes)
        session.refresh(participant)
        _advance_if_done(session, participant, now)


def touch(session: Session, *, participant: Participant, now: datetime, idle_minutes: int | None = None,
          fresh: bool = False) -> list[pool.Held]:
    """Renew the leases of a participant who is active (showed a step, labelled, submitted), and
    claim a replacement for any plan that lapsed meanwhile; their assignments as they are now.
    `fresh`: the participant was read in this transaction already (no need to read it again)."""
    if not fresh:
        session.refresh(participant)
    assignments = pool.refresh_leases(session, participant=participant, now=now, idle_minutes=idle_minutes)
    _advance_if_done(session, participant, now, assignments)
    return assignments


def _writable(session: Session, participant: Participant, assignment: Assignment, now: datetime,
              idle_minutes: int | None, fresh: bool = False) -> Assignment:
    """Renew leases, then look at the assignment as the renewal left it: was it lapsed meanwhile?"""
    held = {a.id: a.status for a in touch(session, participant=participant, now=now, idle_minutes=idle_minutes,
                                          fresh=fresh)}
    if assignment.id in held:  # as read after the renewal
        set_committed_value(assignment, "status", held[assignment.id])
    else:  # not labelling any more: read it as it is
        session.refresh(assignment)
    if assignment.status == "lapsed":
        raise Conflict(
            "This plan was given to another participant because the page was idle for too long. "
            "Your labels so far are kept; continue with your next plan."
        )
    return assignment


def _steps(session: Session, assignment: Assignment) -> tuple[str, ...]:
    return facts.plan_facts(session, assignment.plan_id).steps


def _check_step(session: Session, assignment: Assignment, step: int) -> None:
    check_step(facts.plan_facts(session, assignment.plan_id), step)


def check_step(plan: facts.PlanFacts, step: int) -> None:
    if not 1 <= step <= len(plan.steps):
        raise InvalidInput(f"Step {step} does not exist: this plan has steps 1 to {len(plan.steps)}.")


def record_shown(session: Session, *, participant: Participant, assignment: Assignment, step: int,
                 now: datetime, idle_minutes: int | None = None, fresh: bool = False) -> StepShown | None:
    """Note that the animation showed `step`; the first time is kept, the last updated."""
    _check_step(session, assignment, step)
    assignment = _writable(session, participant, assignment, now, idle_minutes, fresh)
    return _put_shown(session, assignment, step, now)


def _put_shown(session: Session, assignment: Assignment, step: int, now: datetime) -> StepShown | None:
    if assignment.status == "completed":
        return None  # replaying a submitted plan in another tab changes nothing
    row = session.scalar(select(StepShown).where(StepShown.assignment_id == assignment.id, StepShown.step == step))
    if row is None:
        row = StepShown(assignment_id=assignment.id, step=step, first_shown_at=now, last_shown_at=now)
        session.add(row)
        flush_or_retry(session)
    else:
        row.last_shown_at = now
    return row


def _shown_at(session: Session, assignment_id: int) -> dict[int, datetime]:
    """When each shown step of the assignment was first shown."""
    return {step: at for step, at in session.connection().execute(_SHOWN_AT, {"aid": assignment_id})}


@dataclass(frozen=True)
class StoredLabel:
    id: int
    value: int


def _stored_labels(session: Session, assignment_id: int) -> dict[int, StoredLabel]:
    rows = session.connection().execute(_LABELS, {"aid": assignment_id})
    return {step: StoredLabel(label_id, value) for step, label_id, value in rows}


# Labels are read and written as plain rows, in Core statements on table columns built once (no
# ORM objects, no ORM compile and result machinery): a plan's submit touches all of them, and a
# participant labels every step, so these run more than any other statements.
_SHOWN_TABLE = StepShown.__table__.c  # type: ignore[attr-defined]
_LABEL_TABLE = Label.__table__
_LABEL = _LABEL_TABLE.c
_SHOWN_AT = select(_SHOWN_TABLE.step, _SHOWN_TABLE.first_shown_at).where(_SHOWN_TABLE.assignment_id == bindparam("aid"))
_LABELS = select(_LABEL.step, _LABEL.id, _LABEL.value).where(_LABEL.assignment_id == bindparam("aid"))
# The step's "shown" row and its label, if any, in one query (a label exists only for a step
# that was shown).
_STEP_STATE = (
    select(_SHOWN_TABLE.first_shown_at, _LABEL.id, _LABEL.value).select_from(StepShown.__table__)
    .outerjoin(_LABEL_TABLE,
               and_(_LABEL.assignment_id == _SHOWN_TABLE.assignment_id, _LABEL.step == _SHOWN_TABLE.step))
    .where(_SHOWN_TABLE.assignment_id == bindparam("aid"), _SHOWN_TABLE.step == bindparam("step"))
)
_NEW_LABEL = _LABEL_TABLE.insert().values(
    assignment_id=bindparam("aid"), step=bindparam("step"), action=bindparam("action"), value=bindparam("value"),
    shown_at=bindparam("shown_at", type_=_LABEL.shown_at.type),
    labelled_at=bindparam("now", type_=_LABEL.labelled_at.type), updated_at=bindparam("now", type_=_LABEL.updated_at.type),
    changes=0)
_CHANGE_LABEL = (
    update(_LABEL_TABLE).where(_LABEL.id == bindparam("label_id"))
    .values(value=bindparam("value"), updated_at=bindparam("now", type_=_LABEL.updated_at.type),
            changes=_LABEL.changes + 1)
)


def _write_label(session: Session, *, assignment_id: int, plan: facts.PlanFacts, step: int, value: int,
                 shown_at: datetime, stored: StoredLabel | None, now: datetime) -> None:
    """Insert the step's label, or change it if `value` differs from the `stored` one."""
    if stored is None:
        try:
            session.connection().execute(_NEW_LABEL, {
                "aid": assignment_id, "step": step, "action": plan.steps[step - 1], "value": value,
                "shown_at": shown_at, "now": now})
        except IntegrityError as error:  # a concurrent request stored it first: rerun, then see theirs
            raise RetryTransaction() from error
    elif stored.value != value:
        session.connection().execute(_CHANGE_LABEL, {"label_id": stored.id, "value": value, "now": now})


def set_label(session: Session, *, assignment_id: int, plan: facts.PlanFacts, step: int, value: int,
              completed: bool, now: datetime) -> int:
    """Store or change one step's label of an assignment its participant may write to (checked
    by the caller; `completed` if it was submitted); the value stored."""
    found = session.connection().execute(_STEP_STATE, {"aid": assignment_id, "step": step}).first()
    stored = StoredLabel(found[1], found[2]) if found is not None and found[1] is not None else None
    if completed:
        if stored is not None and stored.value == value:
            return value
        raise Conflict("This plan was already submitted; its labels can no longer change.")
    if found is None:
        raise Conflict(f"Step {step} has not been shown yet: play the animation up to it first.")
    _write_label(session, assignment_id=assignment_id, plan=plan, step=step, value=value, shown_at=found[0],
                 stored=stored, now=now)
    return value


def parse_label_value(raw: str | None) -> int:
    if raw in ("1", "explicable"):
        return 1
    if raw in ("0", "inexplicable"):
        return 0
    raise InvalidInput("A label is 1 (explicable) or 0 (inexplicable).")


def record_label(session: Session, *, participant: Participant, assignment: Assignment, step: int,
                 value: int, now: datetime, idle_minutes: int | None = None, fresh: bool = False) -> int:
    """Store (or change, before submission) the label of one action; the value stored."""
    _check_step(session, assignment, step)
    assignment = _writable(session, participant, assignment, now, idle_minutes, fresh)
    return set_label(session, assignment_id=assignment.id, plan=facts.plan_facts(session, assignment.plan_id),
                     step=step, value=value, completed=assignment.status == "completed", now=now)


def parse_plan_labels(form: Mapping[str, str], step_count: int) -> dict[int, int]:
    """The `label-<step>` fields of a plan form, checked against the plan's length."""
    labels: dict[int, int] = {}
    for key, raw in form.items():
        if not key.startswith("label-"):
            continue
        suffix = key.removeprefix("label-")
        if not suffix.isdigit() or not 1 <= int(suffix) <= step_count:
            raise InvalidInput(f"Wrong labels: this plan has {step_count} actions, but the form labels {key!r}.")
        labels[int(suffix)] = parse_label_value(raw)
    return labels


def submit_plan(session: Session, *, participant: Participant, assignment: Assignment,
                labels: dict[int, int], now: datetime, idle_minutes: int | None = None, fresh: bool = False) -> None:
    """Submit a plan's labels: every action labelled, every labelled step shown, then final."""
    assignment = _writable(session, participant, assignment, now, idle_minutes, fresh)
    plan = facts.plan_facts(session, assignment.plan_id)
    count = len(plan.steps)
    stored = _stored_labels(session, assignment.id)
    if assignment.status == "completed":
        if all(step in stored and stored[step].value == v for step, v in labels.items()):
            return
        raise Conflict("This plan was already submitted with other labels; they can no longer change.")
    merged = {step: label.value for step, label in stored.items()} | labels
    missing = [step for step in range(1, count + 1) if step not in merged]
    if missing:
        raise InvalidInput(
            f"Label every action before submitting: {len(missing)} of {count} still unlabelled "
            f"(step{'s' if len(missing) > 1 else ''} {', '.join(map(str, missing))})."
        )
    shown = _shown_at(session, assignment.id)
    unseen = [step for step in sorted(labels) if step not in shown]
    if unseen:
        raise InvalidInput(f"Steps {', '.join(map(str, unseen))} were not shown yet; watch the whole plan first.")
    for step, value in sorted(labels.items()):
        _write_label(session, assignment_id=assignment.id, plan=plan, step=step, value=value, shown_at=shown[step],
                     stored=stored.get(step), now=now)
    if not pool.complete_slot(session, assignment=assignment, now=now):
        raise Conflict("This plan was given to another participant meanwhile; continue with your next plan.")
    assignment.status = "completed"
    assignment.completed_at = now
    session.flush()
    _advance_if_done(session, participant, now, pool.held_assignments(session, participant.id))


def parse_answers(form: Mapping[str, str], questions: list[dict[str, object]]) -> dict[str, str]:
    """The questionnaire's answers: exactly one valid option for every question, nothing else."""
    by_id = {str(q["id"]): q for q in questions}
    answers: dict[str, str] = {}
    for key, value in form.items():
        if not key.startswith("q-"):
            continue
        qid = key.removeprefix("q-")
        if qid not in by_id:
            raise InvalidInput(f"Unknown question {qid!r}.")
        options = {str(o["value"]) for o in by_id[qid]["options"]}  # type: ignore[union-attr]
        if value not in options:
            raise InvalidInput(f"Question {qid}: {value!r} is not one of its answers.")
        answers[qid] = value
    missing = [qid for qid in by_id if qid not in answers]
    if missing:
        raise InvalidInput(f"Please answer every question ({len(missing)} unanswered: {', '.join(missing)}).")
    return answers


def submit_questionnaire(session: Session, *, participant: Participant, answers: dict[str, str],
                         now: datetime) -> None:
    session.refresh(participant)
    stored = {a.question_id: a.value for a in session.scalars(
        select(QuestionnaireAnswer).where(QuestionnaireAnswer.participant_id == participant.id))}
    if participant.stage == "completed":
        if stored == answers:
            return
        raise Conflict("Your answers were already recorded and can no longer change.")
    if participant.stage != "questionnaire":
        raise Conflict("The questionnaire comes after the plans; finish labelling first.")
    session.add_all(QuestionnaireAnswer(participant_id=participant.id, question_id=qid, value=value,
                                        answered_at=now) for qid, value in answers.items())
    flush_or_retry(session)
    _complete(session, participant, now)


def needs_questionnaire(participant: Participant, version: StudyVersion | facts.VersionFacts) -> bool:
    return stage_after_plans(version, participant.phase) == "questionnaire"


def stage_after_plans(version: StudyVersion | facts.VersionFacts, phase: str) -> str:
    """Where a participant of `phase` goes once every plan is submitted."""
    return "questionnaire" if questions_in_phase(version, phase) > 0 else "completed"


def completion_code(version: facts.VersionFacts) -> str:
    """The code a participant who completed is shown (the study's own, else one of their own)."""
    return version.settings.get("completion_code") or secrets.token_hex(4).upper()


def _advance_if_done(session: Session, participant: Participant, now: datetime,
                     assignments: list[pool.Held] | list[Assignment] | None = None) -> None:
    """After the last plan: on to the questionnaire (training phase) or to completion.
    `assignments`: the participant's, as read in this transaction (else they are read here)."""
    if participant.stage != "labelling":
        return
    if assignments is None:
        assignments = pool.assignments_of(session, participant)
    if any(a.status == "active" for a in assignments):
        return
    if needs_questionnaire(participant, facts.version_facts(session, participant.study_version_id)):
        participant.stage = "questionnaire"
    else:
        _complete(session, participant, now)
    session.flush()


def _complete(session: Session, participant: Participant, now: datetime) -> None:
    version = facts.version_facts(session, participant.study_version_id)
    participant.stage = "completed"
    participant.completed_at = now
    participant.completion_code = completion_code(version)
    session.flush()
