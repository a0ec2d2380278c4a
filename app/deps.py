"""FastAPI dependencies, as `Annotated` aliases the routes take as parameters.

"Load or 404" lives here once: a route that names `StudyDep`, `ParticipantDep` or
`AssignmentDep` gets the row or never runs, and the participant's form token is checked by
`ParticipantFormDep` before any route body can write.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Path, Request
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.config import Settings
from app.errors import Forbidden, NotFound
from app.models import Assignment, Participant, Study
from app.security import check_form_token

VISITOR_COOKIE = "explicable_visitor"


def participant_cookie(slug: str) -> str:
    return f"explicable_p_{slug}"


class NoSession(Forbidden):
    """No participant session for this study in this browser; GET pages redirect to the link."""

    title = "Session not found"

    def __init__(self, slug: str) -> None:
        super().__init__("Your session for this study was not found. Open your study link again to continue.")
        self.slug = slug


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_session(request: Request) -> Iterator[Session]:
    session: Session = request.app.state.session_factory()
    try:
        yield session
    finally:
        session.close()


SettingsDep = Annotated[Settings, Depends(get_settings)]
SessionDep = Annotated[Session, Depends(get_session)]


def get_study(slug: Annotated[str, Path(max_length=100)], session: SessionDep) -> Study:
    study = session.scalar(select(Study).where(Study.slug == slug))
    if study is None:
        raise NotFound(f"There is no study called {slug!r}. Check the link you were given.")
    return study


StudyDep = Annotated[Study, Depends(get_study)]


def get_participant(request: Request, study: StudyDep, session: SessionDep) -> Participant:
    token = request.cookies.get(participant_cookie(study.slug))
    participant = session.scalar(select(Participant).where(Participant.session_token == token)) if token else None
    if participant is None or participant.study_id != study.id:
        raise NoSession(study.slug)
    return participant


ParticipantDep = Annotated[Participant, Depends(get_participant)]


async def check_participant_form(request: Request, participant: ParticipantDep, settings: SettingsDep) -> Participant:
    """The form's token must have been issued for this participant's session, and be fresh."""
    form = await request.form()
    token = form.get("csrf")
    check_form_token(settings.secret_key, participant.session_token, token if isinstance(token, str) else None,
                     max_age=settings.csrf_max_age_seconds)
    return participant


ParticipantFormDep = Annotated[Participant, Depends(check_participant_form)]


def get_assignment(assignment_id: Annotated[int, Path(ge=1)], participant: ParticipantDep,
                   session: SessionDep) -> Assignment:
    assignment = session.get(Assignment, assignment_id)
    if assignment is None:
        raise NotFound("This plan does not exist.")
    if assignment.participant_id != participant.id:
        raise Forbidden("This plan was assigned to another participant; you can only answer your own.")
    return assignment


AssignmentDep = Annotated[Assignment, Depends(get_assignment)]
