"""A car-study database with simulated training labels, for the retrain/generate/publish tests.

The labels are written as the participant flow writes them (participant, completed assignment,
one label per step); the browser-level loop goes through HTTP instead (tests/browser).
"""

from __future__ import annotations

import secrets
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from app.db import run_write
from app.models import Assignment, Label, Participant, Plan, Study, StudyVersion, utcnow
from app.services.importer import import_package, load_package
from planner.features import LabelRow

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def import_study(factory: sessionmaker[Session], name: str = "car") -> None:
    package = load_package(STUDIES / name)
    with factory() as session:
        run_write(session, lambda s: import_package(s, package))


def simulated_rows(name: str = "car", participants: int = 4, split: str = "train") -> list[LabelRow]:
    from planner.study import load_study, reference_human
    from planner.synthetic import simulate_labels

    study = load_study(STUDIES / name)
    human, _ = reference_human(study)
    return simulate_labels(study, participants=participants, seed=0, noise=0.1, split=split, human=human,
                           criterion="optimal")


def insert_labels(factory: sessionmaker[Session], slug: str, rows: list[LabelRow], phase: str = "train") -> int:
    """Store `rows` as submitted labels of the study's latest version; returns the label count."""
    def work(session: Session) -> int:
        study = session.scalar(select(Study).where(Study.slug == slug))
        assert study is not None
        version = session.scalar(select(StudyVersion).where(StudyVersion.study_id == study.id)
                                 .order_by(StudyVersion.number.desc()))
        assert version is not None
        plans = {p.key: p for p in session.scalars(select(Plan).where(Plan.study_version_id == version.id))}
        people: dict[str, Participant] = {}
        assignments: dict[tuple[str, str], Assignment] = {}
        now = utcnow()
        for r in rows:
            person = people.get(r.participant)
            if person is None:
                person = people[r.participant] = Participant(
                    study_id=study.id, study_version_id=version.id, external_id=f"{phase}-{r.participant}",
                    session_token=secrets.token_hex(16), seed=1, phase=phase, stage="completed",
                    started_at=now, completed_at=now)
                session.add(person)
                session.flush()
            key = (r.participant, r.plan_id)
            assignment = assignments.get(key)
            if assignment is None:
                assignment = assignments[key] = Assignment(
                    participant_id=person.id, plan_id=plans[r.plan_id].id, status="completed",
                    position=1 + sum(1 for p, _ in assignments if p == r.participant), completed_at=now)
                session.add(assignment)
                session.flush()
            session.add(Label(assignment_id=assignment.id, step=r.step, action=r.action, value=r.label,
                              shown_at=now))
        return len(rows)

    with factory() as session:
        return run_write(session, work)
