"""An admin's changes to a study: open or close it to new participants, switch its phase.

Both leave participants who already started alone: they keep their phase, plans and place.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db import run_write
from app.errors import InvalidInput, NotFound
from app.models import Study

PHASES = ("train", "test")


@dataclass(frozen=True)
class StudyState:
    slug: str
    is_open: bool
    phase: str


def _study(session: Session, slug: str) -> Study:
    study = session.scalar(select(Study).where(Study.slug == slug))
    if study is None:
        raise NotFound(f"There is no study called {slug!r}.")
    return study


def set_open(session: Session, *, slug: str, is_open: bool) -> StudyState:
    study = _study(session, slug)
    study.is_open = is_open
    return StudyState(study.slug, study.is_open, study.current_phase)


def set_phase(session: Session, *, slug: str, phase: str) -> StudyState:
    """Which phase's plans new participants get (train: labels + questionnaire; test: labels)."""
    if phase not in PHASES:
        raise InvalidInput(f"The phase must be train or test, not {phase!r}.")
    study = _study(session, slug)
    study.current_phase = phase
    return StudyState(study.slug, study.is_open, study.current_phase)


def open_or_close(session: Session, *, slug: str, is_open: bool) -> StudyState:
    return run_write(session, lambda s: set_open(s, slug=slug, is_open=is_open))


def switch_phase(session: Session, *, slug: str, phase: str) -> StudyState:
    return run_write(session, lambda s: set_phase(s, slug=slug, phase=phase))
