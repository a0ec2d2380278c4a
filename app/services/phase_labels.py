"""The labels of one phase of a study version, as the learning pipeline reads them.

Only submitted plans count (a plan a participant left mid-way is not a sample), and only plans
of the given study version: labels of an older version's plans name plans the current package
may no longer have. Each row is a `planner.features.LabelRow`.
"""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import Assignment, Label, Participant, Plan, Problem
from planner.features import LabelRow


def phase_labels(session: Session, *, version_id: int, phase: str,
                 plan_keys: set[str] | None = None) -> list[LabelRow]:
    """Every label of submitted `phase` plans of the version (optionally only `plan_keys`)."""
    query = (
        select(Problem.name, Plan.key, Participant.external_id, Label.step, Label.action, Label.value)
        .join(Assignment, Assignment.id == Label.assignment_id)
        .join(Participant, Participant.id == Assignment.participant_id)
        .join(Plan, Plan.id == Assignment.plan_id)
        .join(Problem, Problem.id == Plan.problem_id)
        .where(Plan.study_version_id == version_id, Plan.phase == phase, Participant.phase == phase,
               Assignment.status == "completed")
        .order_by(Participant.id, Assignment.position, Label.step)
    )
    if plan_keys is not None:
        query = query.where(Plan.key.in_(plan_keys))
    return [LabelRow(problem, key, participant, step, action, value)
            for problem, key, participant, step, action, value in session.execute(query)]
