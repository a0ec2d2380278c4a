"""Which M_H a job computes against: a stored human-model version, or the study's base model.

The console (issue 10) stores approved M_H versions (`HumanModelVersion`: number, pddl,
sha256). Until a study has one, the base `human.pddl` of its latest version stands in as
"version None". `resolve` is the one place jobs ask; it refuses a version that does not exist.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session

import app.models as models
from app.errors import NotFound


@dataclass(frozen=True)
class HumanChoice:
    number: int | None          # None: the study version's base human.pddl
    text: str

    @property
    def label(self) -> str:
        return "base human.pddl" if self.number is None else f"human-model version {self.number}"


def _versions_table() -> type | None:
    return getattr(models, "HumanModelVersion", None)


def latest_number(session: Session, study_id: int) -> int | None:
    """The newest approved human-model version of a study (None when it has none)."""
    table = _versions_table()
    if table is None:
        return None
    return session.scalar(select(table.number).where(table.study_id == study_id)  # type: ignore[attr-defined]
                          .order_by(table.number.desc()).limit(1))  # type: ignore[attr-defined]


def resolve(session: Session, *, study_id: int, base_text: str, number: int | None,
            latest_if_none: bool = True) -> HumanChoice:
    """The M_H numbered `number`; with None, the latest approved one (or the base model)."""
    table = _versions_table()
    if number is None and latest_if_none:
        number = latest_number(session, study_id)
    if number is None or number == 0:
        return HumanChoice(None, base_text)
    if table is None:
        raise NotFound(f"human-model version {number}: this installation stores no human-model versions")
    pddl = session.scalar(select(table.pddl).where(table.study_id == study_id,  # type: ignore[attr-defined]
                                                   table.number == number))  # type: ignore[attr-defined]
    if pddl is None:
        raise NotFound(f"the study has no human-model version {number}")
    return HumanChoice(number, pddl)
