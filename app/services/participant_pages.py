"""The read side of the participant pages: who is asking, where they are, and what each page shows.

Routes hand in what the request carried (the study slug, the session cookie, an assignment id)
and get back a typed view (`app.services.views`) or a `Redirect`; they never see a model or a
query. Each function runs inside one `Database.run` call, so a page costs one session and one
connection, held only while these queries run. Who may see what is decided here too: a request
whose cookie is not a participant of this study gets `NoSession`, someone else's assignment a 403.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import datetime
from functools import lru_cache
from collections.abc import Sequence
from typing import Any

from sqlalchemy import Integer, and_, bindparam, select
from sqlalchemy.orm import Session

from app.config import project_root
from app.db import engine_of
from app.db_direct import DirectConnection, DirectStatement, run_direct_read
from app.errors import Forbidden, NoSession, NotFound
from app.models import MAX_ID, Assignment, Label, Participant, Plan, StepShown, Study, StudyVersion
from app.services import offer
from app.services.facts import VersionFacts, cached, known, version_facts
from app.services.offer import StudyOffer
from app.services.phase import phase_view
from app.services.views import (
    ConsentPage,
    DonePage,
    InstructionsPage,
    NoPlacesPage,
    ParticipantView,
    PlanPage,
    PlanRow,
    Progress,
    QuestionnairePage,
    Redirect,
    StudyView,
    VersionView,
)
from app.services.wording import describe_action, describe_atom, phrase_order, phrasebook_of

# Study slugs are package folder names; anything else (a NUL byte, 10 kB of text) names no study
# and is answered 404 without reaching the database.
_SLUG = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
# Session tokens are `secrets.token_urlsafe(32)`: 43 URL-safe characters.
_TOKEN = re.compile(r"[A-Za-z0-9_-]{20,64}")
_STUDY, _PARTICIPANT, _ASSIGNMENT, _SHOWN, _LABEL = (
    model.__table__.c for model in (Study, Participant, Assignment, StepShown, Label))  # type: ignore[attr-defined]


def valid_slug(slug: str) -> bool:
    return _SLUG.fullmatch(slug) is not None


def valid_token(token: str | None) -> bool:
    return token is not None and _TOKEN.fullmatch(token) is not None


def find_study(session: Session, slug: str) -> Study:
    study = session.scalar(select(Study).where(Study.slug == slug)) if valid_slug(slug) else None
    if study is None:
        raise NotFound(f"There is no study called {slug[:100]!r}. Check the link you were given.")
    return study


def find_participant(session: Session, *, slug: str, token: str | None) -> tuple[Study, Participant]:
    """The study at `slug` and the participant whose session cookie is `token`, in one query."""
    if not valid_token(token):
        return find_study(session, slug), _no_session(slug)
    row = session.execute(
        select(Study, Participant).join(Participant, Participant.study_id == Study.id)
        .where(Study.slug == slug, Participant.session_token == token)
    ).first() if valid_slug(slug) else None
    if row is None:
        find_study(session, slug)  # 404 for an unknown study, else "no session"
        _no_session(slug)
    return row[0], row[1]


def _no_session(slug: str) -> Any:
    raise NoSession(slug)


def find_assignment(session: Session, participant: Participant, assignment_id: int) -> Assignment:
    assignment = session.get(Assignment, assignment_id) if 1 <= assignment_id <= MAX_ID else None
    if assignment is None:
        raise NotFound("This plan does not exist.")
    if assignment.participant_id != participant.id:
        raise Forbidden("This plan was assigned to another participant; you can only answer your own.")
    return assignment


def participant_view(study: Study, participant: Participant) -> ParticipantView:
    return ParticipantView(id=participant.id, slug=study.slug, session_token=participant.session_token,
                           stage=participant.stage, phase=participant.phase,
                           resume_code=participant.resume_code)


def study_view(study: Study) -> StudyView:
    return StudyView(slug=study.slug, is_open=study.is_open, phase=study.current_phase)


def version_view(version: StudyVersion) -> VersionView:
    return VersionView(
        name=version.name, description=version.description, instructions=version.instructions,
        consent=version.consent, questionnaire=tuple(version.questionnaire),
        plans_per_participant=int(version.settings.get("plans_per_participant", 0) or 0),
        completion_code=version.settings.get("completion_code"),
        redirect_url=version.settings.get("redirect_url"),
    )


def _version(session: Session, participant: Participant) -> StudyVersion:
    version = session.get(StudyVersion, participant.study_version_id)
    assert version is not None  # a foreign key
    return version


def latest_version(session: Session, study: Study) -> StudyVersion | None:
    return session.scalar(
        select(StudyVersion).where(StudyVersion.study_id == study.id).order_by(StudyVersion.number.desc()).limit(1)
    )


def current_url(session: Session, study: Study, participant: Participant) -> str:
    """Where this participant is in the study: the page to resume on."""
    base = f"/s/{study.slug}"
    if participant.stage == "instructions":
        return f"{base}/instructions"
    if participant.stage == "labelling":
        next_id = session.scalar(
            select(Assignment.id).where(Assignment.participant_id == participant.id, Assignment.status == "active")
            .order_by(Assignment.position, Assignment.id).limit(1)
        )
        # No active plan while labelling: a lapsed one awaits its replacement, which the next
        # write (any form, or the plan page's recheck) claims.
        return f"{base}/plans/{next_id}" if next_id is not None else f"{base}/full"
    if participant.stage == "questionnaire":
        return f"{base}/questionnaire"
    if participant.stage == "no_places":
        return f"{base}/full"
    return f"{base}/done"


def progress(session: Session, participant: Participant) -> tuple[Progress, list[int]]:
    """Plans done of plans given, and the positions (in order) that count: one query."""
    return _progress_of(session.execute(
        select(Assignment.position, Assignment.status).where(Assignment.participant_id == participant.id)
    ).all())


def _progress_of(rows: Sequence[Sequence[Any]]) -> tuple[Progress, list[int]]:
    """From the participant's assignments' (position, status)."""
    positions = sorted({position for position, status in rows if status != "lapsed"})
    done = {position for position, status in rows if status == "completed"}
    return Progress(total=len(positions), done=len(done)), positions


# --- the pages ---------------------------------------------------------------------------------


def landing(session: Session, *, now: datetime) -> list[StudyOffer]:
    """The studies a newcomer can take part in now (see `app.services.offer`)."""
    return offer.offered_studies(session, now=now)


def study_link(session: Session, *, slug: str, token: str | None, now: datetime) -> Redirect | ConsentPage | StudyOffer:
    """The study link: a browser that carries a participant's cookie resumes where it left off;
    anyone else, with or without a PROLIFIC_PID, sees the consent page, or (a `StudyOffer`) why
    the study takes nobody new now. The answer never depends on whether some PID is already
    taken (a stranger with a PID learns nothing)."""
    study = find_study(session, slug)
    if valid_token(token):
        participant = session.scalar(select(Participant).where(Participant.session_token == token,
                                                               Participant.study_id == study.id))
        if participant is not None:
            return Redirect(current_url(session, study, participant))
    offered = offer.study_offer(session, study=study, now=now)
    version = latest_version(session, study)
    if not offered.offered or version is None or offered.phase is None:
        return offered
    return ConsentPage(study=study_view(study), version=version_view(version), phase=offered.phase)


def _page_of(session: Session, *, slug: str, token: str | None,
             stage: str) -> tuple[Study, Participant, StudyVersion] | Redirect:
    study, participant = find_participant(session, slug=slug, token=token)
    if participant.stage != stage:
        return Redirect(current_url(session, study, participant))
    return study, participant, _version(session, participant)


def instructions_page(session: Session, *, slug: str, token: str | None) -> InstructionsPage | Redirect:
    found = _page_of(session, slug=slug, token=token, stage="instructions")
    if isinstance(found, Redirect):
        return found
    study, participant, version = found
    return InstructionsPage(study=study_view(study), version=version_view(version),
                            participant=participant_view(study, participant),
                            phase=phase_view(session, version=version, phase=participant.phase))


def questionnaire_page(session: Session, *, slug: str, token: str | None) -> QuestionnairePage | Redirect:
    found = _page_of(session, slug=slug, token=token, stage="questionnaire")
    if isinstance(found, Redirect):
        return found
    study, participant, version = found
    return QuestionnairePage(study=study_view(study), version=version_view(version),
                             participant=participant_view(study, participant),
                             progress=progress(session, participant)[0])


def done_page(session: Session, *, slug: str, token: str | None) -> DonePage | Redirect:
    found = _page_of(session, slug=slug, token=token, stage="completed")
    if isinstance(found, Redirect):
        return found
    study, participant, version = found
    view = version_view(version)
    code = participant.completion_code
    redirect = str(view.redirect_url).replace("{code}", code or "") if view.redirect_url else None
    return DonePage(study=study_view(study), version=view, participant=participant_view(study, participant),
                    code=code, redirect=redirect)


def no_places_page(study: Study, participant: Participant, session: Session) -> NoPlacesPage:
    return NoPlacesPage(study=study_view(study), version=version_view(_version(session, participant)),
                        participant=participant_view(study, participant))


def _predicate(atom: str) -> str:
    return atom.strip("()").split(" ", 1)[0]


def renderer_name(settings: dict[str, Any]) -> str:
    """The study's renderer if static/js/renderers/ has it, else the generic one."""
    return _known_renderer(str(settings.get("renderer") or "generic"))


@lru_cache(maxsize=64)
def _known_renderer(name: str) -> str:
    known = name.isidentifier() and (project_root() / "static" / "js" / "renderers" / f"{name}.js").is_file()
    return name if known else "generic"


@dataclass(frozen=True)
class _PlanContent:
    """What a plan's page shows that depends only on the plan and its version (both immutable):
    worded once per process, not on every visit."""

    key: str
    actions: tuple[tuple[str, str, tuple[str, ...], tuple[str, ...]], ...]  # action, words, added, deleted
    initial_words: tuple[str, ...]
    static_words: tuple[str, ...]
    goal_words: tuple[str, ...]
    player: dict[str, Any]


def _plan_content(session: Session, plan_id: int, version: VersionFacts) -> _PlanContent:
    def load() -> _PlanContent:
        plan = session.get(Plan, plan_id)
        assert plan is not None  # a foreign key
        words = version.phrasebook
        frames = plan.animation["steps"]
        # Facts no action changes (the road map) go in a folded list; older imports lack "fluents".
        fluents = set(plan.animation.get("fluents") or {_predicate(a) for a in plan.animation["initial"]})
        return _PlanContent(
            key=plan.key,
            actions=tuple((frame["action"], describe_action(frame["action"]),
                           tuple(describe_atom(a, words) for a in frame["added"]),
                           tuple(describe_atom(a, words) for a in frame["deleted"])) for frame in frames),
            initial_words=tuple(describe_atom(a, words) for a in sorted(
                (a for a in plan.animation["initial"] if _predicate(a) in fluents), key=phrase_order(words))),
            static_words=tuple(describe_atom(a, words) for a in plan.animation["initial"]
                               if _predicate(a) not in fluents),
            goal_words=tuple(describe_atom(a, words) for a in plan.animation["goal"]),
            player={"renderer": renderer_name(version.settings), "initial": plan.animation["initial"],
                    "goal": plan.animation["goal"], "objects": plan.animation.get("objects", {}), "steps": frames,
                    "plan": plan.key},
        )

    return cached(session, ("plan page", plan_id, version.id), load)


def valid_address(slug: str, token: str | None, assignment_id: int) -> bool:
    """Whether a plan form's address (study, session cookie, assignment) can name a row at all:
    else the long way says what is wrong, and the short ways (`participant_actions`) leave it to it."""
    return token is not None and valid_slug(slug) and valid_token(token) and 1 <= assignment_id <= MAX_ID


def find_plan_target(session: Session, *, slug: str, token: str | None,
                     assignment_id: int) -> tuple[Study, Participant, Assignment]:
    """The study, the participant whose cookie is `token` and their assignment `assignment_id`,
    in one query; the long way (`find_participant`, `find_assignment`) only to say what is wrong."""
    row = session.execute(
        select(Study, Participant, Assignment)
        .join(Participant, Participant.study_id == Study.id)
        .join(Assignment, Assignment.participant_id == Participant.id)
        .where(Study.slug == slug, Participant.session_token == token, Assignment.id == assignment_id)
        .execution_options(populate_existing=True)
    ).first() if valid_address(slug, token, assignment_id) else None
    if row is not None:
        return row[0], row[1], row[2]
    study, participant = find_participant(session, slug=slug, token=token)
    return study, participant, find_assignment(session, participant, assignment_id)


def plan_page(session: Session, *, slug: str, token: str | None, assignment_id: int,
              focus_step: int | None) -> PlanPage | Redirect:
    """The plan page, or a redirect to where the participant really is (a plan already
    submitted or given to someone else, a later stage).

    The usual visit (the participant labelling, the plan active, its version's and plan's facts
    in this process already) is two Core statements on a direct connection, no transaction
    (`_plan_page_short`); anything else the ORM way below, which also says what is wrong."""
    if valid_address(slug, token, assignment_id):
        assert token is not None
        page = run_direct_read(engine_of(session), lambda c: _plan_page_short(
            c, slug=slug, token=token, assignment_id=assignment_id, focus_step=focus_step))
        if page is not None:
            return page
    study, participant, assignment = find_plan_target(session, slug=slug, token=token, assignment_id=assignment_id)
    if not _on_plan(participant.stage, assignment.status):
        return Redirect(current_url(session, study, participant))
    version = version_facts(session, participant.study_version_id)
    content = _plan_content(session, assignment.plan_id, version)
    seen = session.execute(_SEEN.statement, {"aid": assignment.id}).all()
    done, positions = progress(session, participant)
    return _page(study_view(study), version, participant_view(study, participant), assignment.id,
                 assignment.position, content, seen, done, positions, focus_step)


def _on_plan(stage: str, status: str) -> bool:
    """Whether the plan page shows the plan (both ways): the participant labelling, it active."""
    return stage == "labelling" and status == "active"


# The participant (by study slug and session cookie) with every assignment: for the plan page.
_PAGE_TARGET = DirectStatement(
    select(_STUDY.slug, _STUDY.is_open, _STUDY.current_phase, _PARTICIPANT.id, _PARTICIPANT.session_token,
           _PARTICIPANT.stage, _PARTICIPANT.phase, _PARTICIPANT.resume_code, _PARTICIPANT.study_version_id,
           _ASSIGNMENT.id, _ASSIGNMENT.plan_id, _ASSIGNMENT.position, _ASSIGNMENT.status)
    .select_from(Study.__table__.join(Participant.__table__, _PARTICIPANT.study_id == _STUDY.id)
                 .join(Assignment.__table__, _ASSIGNMENT.participant_id == _PARTICIPANT.id))
    .where(_STUDY.slug == bindparam("slug"), _PARTICIPANT.session_token == bindparam("token")))
# An assignment's shown steps with their labels (labels exist only for shown steps): one query for both.
_SEEN = DirectStatement(
    select(_SHOWN.step, _LABEL.value).select_from(StepShown.__table__.outerjoin(
        Label.__table__, and_(_LABEL.assignment_id == _SHOWN.assignment_id, _LABEL.step == _SHOWN.step)))
    .where(_SHOWN.assignment_id == bindparam("aid", type_=Integer)))


def _plan_page_short(connection: DirectConnection, *, slug: str, token: str, assignment_id: int,
                     focus_step: int | None) -> PlanPage | None:
    """The plan page from two statements, or None: the ORM way answers (a redirect, an error,
    facts this process has not loaded yet)."""
    rows = connection.execute(_PAGE_TARGET, {"slug": slug, "token": token})
    mine = next((row for row in rows if row[9] == assignment_id), None)
    if mine is None or not _on_plan(mine[5], mine[12]):
        return None
    version: VersionFacts | None = known(connection.engine, ("version", mine[8]))
    content: _PlanContent | None = known(connection.engine, ("plan page", mine[10], mine[8])) if version else None
    if version is None or content is None:
        return None
    seen = connection.execute(_SEEN, {"aid": assignment_id})
    done, positions = _progress_of([(row[11], row[12]) for row in rows])
    study = StudyView(slug=mine[0], is_open=mine[1], phase=mine[2])
    participant = ParticipantView(id=mine[3], slug=mine[0], session_token=mine[4], stage=mine[5], phase=mine[6],
                                  resume_code=mine[7])
    return _page(study, version, participant, assignment_id, mine[11], content, seen, done, positions, focus_step)


def _page(study: StudyView, version: VersionFacts, participant: ParticipantView, assignment_id: int,
          position: int, content: _PlanContent, seen: Sequence[Sequence[Any]], done: Progress,
          positions: list[int], focus_step: int | None) -> PlanPage:
    shown = {step for step, _ in seen}
    labels = {step: value for step, value in seen if value is not None}
    rows = tuple(PlanRow(step=k, action=action, words=words, shown=k in shown, label=labels.get(k),
                         added=added, deleted=deleted)
                 for k, (action, words, added, deleted) in enumerate(content.actions, start=1))
    base = f"/s/{study.slug}/plans/{assignment_id}"
    return PlanPage(
        study=study, version=version.view, participant=participant,
        assignment_id=assignment_id, plan_key=content.key, rows=rows, renderer=content.player["renderer"],
        next_unshown=next((r.step for r in rows if not r.shown), None), progress=done,
        position=positions.index(position) + 1 if position in positions else None,
        focus_step=focus_step, initial_words=content.initial_words, static_words=content.static_words,
        goal_words=content.goal_words,
        player={**content.player, "shown": sorted(shown), "labels": {str(k): v for k, v in labels.items()},
                "urls": {"shown": f"{base}/shown", "label": f"{base}/labels"}},
    )
