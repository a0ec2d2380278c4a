"""An admin's changes to a study: open or close it to new participants, switch its phase.

Both leave participants who already started alone: they keep their phase, plans and place.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy.orm import Session

from app.db import run_write
from app.services import studies


@dataclass(frozen=True)
class StudyState:
    slug: str
    is_open: bool
    phase: str


def set_open(session: Session, *, slug: str, is_open: bool) -> StudyState:
    study = studies.get_study(session, slug=slug)
    study.is_open = is_open
    return StudyState(study.slug, study.is_open, study.current_phase)


def open_or_close(session: Session, *, slug: str, is_open: bool) -> StudyState:
    return run_write(session, lambda s: set_open(s, slug=slug, is_open=is_open))


def switch_phase(session: Session, *, slug: str, phase: str) -> StudyState:
    """`app.services.studies.set_phase` (what `explicable study phase` does) in its own transaction."""
    study = run_write(session, lambda s: studies.set_phase(s, slug=slug, phase=phase))
    return StudyState(study.slug, study.is_open, study.current_phase)
