"""The participant's requests that write: each one function, run in one `Database.run` call.

Each function finds the participant from what the request carried (slug, session cookie,
assignment id), runs the write from `app.services.flow` in one retried transaction, and says
where the participant goes next, computed in the same session. Nothing is answered before the
commit: an acknowledged label is a stored label.
"""

from __future__ import annotations

from collections.abc import Mapping
from datetime import datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db import engine_of, run_write
from app.db_direct import DirectConnection, run_direct_write
from app.errors import InvalidInput, StudyUnavailable
from app.models import Assignment, Participant, Study, StudyVersion
from app.security import normalize_resume_code
from app.services import flow, guarded_write, hot_path, plan_submit
from app.services.facts import PlanFacts, plan_facts
from app.services.participant_pages import (
    current_url,
    find_participant,
    find_plan_target,
    find_study,
    no_places_page,
    valid_address,
)
from app.services.views import Entered, LabelStored, NoPlacesPage, Redirect


class ResumeNeeded(Exception):
    """This PROLIFIC_PID has a participant already, and the request did not come from their
    browser: only their resume code lets it continue (see `resume`)."""

    def __init__(self, slug: str, pid: str) -> None:
        super().__init__(pid)
        self.slug = slug
        self.pid = pid


def give_consent(session: Session, *, slug: str, token: str | None, external_id: str, anonymous: bool,
                 prolific: flow.ProlificParams, user_agent: str | None, now: datetime) -> Entered:
    """Store the consent of a new participant. The same browser consenting twice (its session
    cookie `token`, or for an anonymous visitor the id derived from its own secret) gets its
    session back; a PID that has a participant already raises `ResumeNeeded`: knowing a PID is
    not being its owner."""
    study = find_study(session, slug)
    if not study.is_open:
        raise StudyUnavailable("This study no longer accepts new participants. Thank you for your interest.")
    participant, created = run_write(session, lambda s: flow.consent(
        s, study_id=study.id, external_id=external_id, prolific=prolific, user_agent=user_agent, now=now))
    if not created and not anonymous and participant.session_token != token:
        raise ResumeNeeded(slug, external_id)
    return Entered(slug=study.slug, session_token=participant.session_token,
                   next_url=current_url(session, study, participant), created=created)


def resume(session: Session, *, slug: str, typed_code: str) -> Entered:
    """Continue as the participant whose resume code this is (a new device, cleared cookies)."""
    study = find_study(session, slug)
    code = normalize_resume_code(typed_code)
    participant = session.scalar(select(Participant).where(
        Participant.study_id == study.id, Participant.resume_code == code)) if code else None
    if participant is None:
        raise InvalidInput("This resume code does not match. It is the code shown at the top of your study "
                           "pages, like ABCD-EFGH; check it and try again.")
    return Entered(slug=study.slug, session_token=participant.session_token,
                   next_url=current_url(session, study, participant))


def start(session: Session, *, slug: str, token: str | None, now: datetime, idle_minutes: int) -> Redirect:
    def work(s: Session) -> Redirect:
        study, participant = find_participant(s, slug=slug, token=token)
        flow.start(s, participant=participant, now=now, idle_minutes=idle_minutes)
        return Redirect(current_url(s, study, participant))

    return run_write(session, work)


def recheck_places(session: Session, *, slug: str, token: str | None, now: datetime,
                   idle_minutes: int) -> NoPlacesPage | Redirect:
    """The "no places" page: try again to claim plans (places free up when idle participants'
    leases run out), or to replace a plan that was given away; else show the page again."""
    study, participant = find_participant(session, slug=slug, token=token)
    if participant.stage == "no_places":
        run_write(session, lambda s: flow.start(s, participant=participant, now=now, idle_minutes=idle_minutes))
    elif participant.stage == "labelling":
        run_write(session, lambda s: flow.touch(s, participant=participant, now=now, idle_minutes=idle_minutes))
    session.refresh(participant)
    url = current_url(session, study, participant)
    if url != f"/s/{study.slug}/full":
        return Redirect(url)
    return no_places_page(study, participant, session)


def _plan_target(session: Session, *, slug: str, token: str | None, assignment_id: int,
                 plan_key: str) -> tuple[Study, Participant, Assignment, PlanFacts]:
    """Study, participant and assignment of a plan form, read inside the write transaction (so
    the write needs not read them again), and the plan the form must be for."""
    study, participant, assignment = find_plan_target(session, slug=slug, token=token, assignment_id=assignment_id)
    plan = plan_facts(session, assignment.plan_id)
    _check_plan_key(plan, plan_key)
    return study, participant, assignment, plan


def _check_plan_key(plan: PlanFacts, plan_key: str) -> None:
    if plan_key != plan.key:
        raise InvalidInput(f"This form is for plan {plan_key[:200]!r}, not for the plan at this address; "
                           "reload the page.")


def _short_target(connection: DirectConnection, *, slug: str, token: str | None, assignment_id: int, plan_key: str,
                  step: int, now: datetime, idle_minutes: int) -> hot_path.Target | None:
    """The plan form's assignment when `hot_path` can serve it (its key and step checked), else None."""
    if not valid_address(slug, token, assignment_id):
        return None
    assert token is not None
    found = hot_path.target(connection, slug=slug, token=token, assignment_id=assignment_id, now=now,
                            idle_minutes=idle_minutes)
    if found is not None:
        _check_plan_key(found.plan, plan_key)
        flow.check_step(found.plan, step)
    return found


def step_shown(session: Session, *, slug: str, token: str | None, assignment_id: int, plan_key: str,
               step: int, labels: Mapping[str, str], now: datetime, idle_minutes: int) -> Redirect:
    """The animation showed `step`. Without JavaScript this is the "show next step" button of
    the plan form, so the labels ticked so far are saved in the same transaction."""

    def short(c: DirectConnection) -> Redirect | None:
        if valid_address(slug, token, assignment_id) and guarded_write.record_shown(
                c, slug=slug, token=token, assignment_id=assignment_id, plan_key=plan_key, step=step, now=now,
                idle_minutes=idle_minutes):
            return Redirect(f"/s/{slug}/plans/{assignment_id}?step={step}#step-{step}")
        found = _short_target(c, slug=slug, token=token, assignment_id=assignment_id, plan_key=plan_key, step=step,
                              now=now, idle_minutes=idle_minutes)
        if found is None:
            return None
        hot_path.record_shown(c, found, step=step, now=now)
        return Redirect(f"/s/{found.study_slug}/plans/{found.assignment_id}?step={step}#step-{step}")

    if not any(name.startswith("label-") for name in labels):  # the animation's notice, no labels with it
        done = run_direct_write(engine_of(session), short)
        if done is not None:
            return done

    def work(s: Session) -> Redirect:
        study, participant, assignment, plan = _plan_target(s, slug=slug, token=token, assignment_id=assignment_id,
                                                            plan_key=plan_key)
        parsed = flow.parse_plan_labels(labels, len(plan.steps))
        flow.record_shown(s, participant=participant, assignment=assignment, step=step, now=now,
                          idle_minutes=idle_minutes, fresh=True)
        for labelled_step, value in sorted(parsed.items()):
            flow.record_label(s, participant=participant, assignment=assignment, step=labelled_step, value=value,
                              now=now, idle_minutes=idle_minutes, fresh=True)
        return Redirect(f"/s/{study.slug}/plans/{assignment.id}?step={step}#step-{step}")

    return run_write(session, work)


def save_label(session: Session, *, slug: str, token: str | None, assignment_id: int, plan_key: str,
               step: int, value: int, now: datetime, idle_minutes: int) -> LabelStored:
    def short(c: DirectConnection) -> LabelStored | None:
        if valid_address(slug, token, assignment_id):
            once = guarded_write.record_label(c, slug=slug, token=token, assignment_id=assignment_id,
                                              plan_key=plan_key, step=step, value=value, now=now,
                                              idle_minutes=idle_minutes)
            if once is not None:
                return LabelStored(step=step, value=once,
                                   next_url=f"/s/{slug}/plans/{assignment_id}?step={step}#step-{step}")
        found = _short_target(c, slug=slug, token=token, assignment_id=assignment_id, plan_key=plan_key, step=step,
                              now=now, idle_minutes=idle_minutes)
        if found is None:
            return None
        stored = hot_path.record_label(c, found, step=step, value=value, now=now)
        return LabelStored(step=step, value=stored,
                           next_url=f"/s/{found.study_slug}/plans/{found.assignment_id}?step={step}#step-{step}")

    done = run_direct_write(engine_of(session), short)
    if done is not None:
        return done

    def work(s: Session) -> LabelStored:
        study, participant, assignment, _ = _plan_target(s, slug=slug, token=token, assignment_id=assignment_id,
                                                         plan_key=plan_key)
        stored = flow.record_label(s, participant=participant, assignment=assignment, step=step, value=value,
                                   now=now, idle_minutes=idle_minutes, fresh=True)
        return LabelStored(step=step, value=stored,
                           next_url=f"/s/{study.slug}/plans/{assignment.id}?step={step}#step-{step}")

    return run_write(session, work)


def submit_plan(session: Session, *, slug: str, token: str | None, assignment_id: int, plan_key: str,
                labels: Mapping[str, str], now: datetime, idle_minutes: int) -> Redirect:
    """Submit a plan: its usual case the short way (`app.services.plan_submit`), else the full way."""

    def short(c: DirectConnection) -> Redirect | None:
        if not valid_address(slug, token, assignment_id):
            return None
        assert token is not None
        found = hot_path.target(c, slug=slug, token=token, assignment_id=assignment_id, now=now,
                                idle_minutes=idle_minutes)
        if found is None:
            return None
        _check_plan_key(found.plan, plan_key)
        url = plan_submit.submit(c, found, labels=flow.parse_plan_labels(labels, len(found.plan.steps)), now=now)
        return None if url is None else Redirect(url)

    done = run_direct_write(engine_of(session), short)
    if done is not None:
        return done

    def work(s: Session) -> Redirect:
        study, participant, assignment, plan = _plan_target(s, slug=slug, token=token, assignment_id=assignment_id,
                                                            plan_key=plan_key)
        parsed = flow.parse_plan_labels(labels, len(plan.steps))
        flow.submit_plan(s, participant=participant, assignment=assignment, labels=parsed, now=now,
                         idle_minutes=idle_minutes, fresh=True)
        return Redirect(current_url(s, study, participant))

    return run_write(session, work)


def submit_questionnaire(session: Session, *, slug: str, token: str | None, fields: Mapping[str, str],
                         now: datetime) -> Redirect:
    study, participant = find_participant(session, slug=slug, token=token)
    version = session.get(StudyVersion, participant.study_version_id)
    assert version is not None
    answers = flow.parse_answers(fields, version.questionnaire)
    run_write(session, lambda s: flow.submit_questionnaire(s, participant=participant, answers=answers, now=now))
    session.refresh(participant)
    return Redirect(current_url(session, study, participant))
