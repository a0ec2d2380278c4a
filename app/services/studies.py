"""Studies as researchers manage them: find one by its slug, switch the phase new participants get.

Reads take the session as it is; writes run inside the caller's write transaction (the CLI and
the routes call them through `app.db.run_write`), so a refused change leaves the database as it was.
"""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.errors import InvalidInput, NotFound
from app.models import Study
from planner.study import SPLITS

#: The phases a study runs, named like the problem splits whose plans they show.
PHASES: tuple[str, ...] = SPLITS


def find_study(session: Session, *, slug: str) -> Study | None:
    """The study whose link is /s/SLUG, or None."""
    return session.scalar(select(Study).where(Study.slug == slug))


def get_study(session: Session, *, slug: str) -> Study:
    """The study whose link is /s/SLUG; `NotFound` when there is none."""
    study = find_study(session, slug=slug)
    if study is None:
        raise NotFound(f"{slug}: no such study")
    return study


def set_phase(session: Session, *, slug: str, phase: str) -> Study:
    """Make new participants of the study label `phase`'s plans; those who started keep theirs.

    Raises `InvalidInput` for a phase other than train or test, `NotFound` for an unknown study.
    """
    if phase not in PHASES:
        raise InvalidInput(f"{slug}: phase must be {' or '.join(PHASES)}, not {phase!r}")
    study = get_study(session, slug=slug)
    study.current_phase = phase
    session.flush()
    return study
