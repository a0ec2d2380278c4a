"""Export what participants gave, in the formats the learning pipeline reads.

LABELS.csv (planner/features.py): `problem, plan_id, participant, step, action, label`, one row
per labelled action, followed by columns the pipeline ignores and researchers want: the study
version, the phase, when the step was first shown, when it was first labelled and last changed,
and how often the participant changed their mind. Only submitted plans by default: a plan whose
participant left mid-way is not a sample. ANSWERS.csv: `participant, question, answer`.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import Assignment, Label, Participant, Plan, Problem, QuestionnaireAnswer, Study, StudyVersion

LABEL_COLUMNS = ("problem", "plan_id", "participant", "step", "action", "label", "study_version", "phase",
                 "assignment_status", "shown_at", "labelled_at", "updated_at", "changes")
ANSWER_COLUMNS = ("participant", "question", "answer", "study_version", "answered_at")


@dataclass(frozen=True)
class Export:
    labels_csv: str
    answers_csv: str
    label_rows: int
    answer_rows: int
    participants: int


def export_study(session: Session, study: Study, *, include_unsubmitted: bool = False) -> Export:
    statuses = ("completed", "active", "lapsed") if include_unsubmitted else ("completed",)
    rows = session.execute(
        select(Problem.name, Plan.key, Participant.external_id, Label, StudyVersion.number, Plan.phase,
               Assignment.status)
        .join(Assignment, Assignment.id == Label.assignment_id)
        .join(Participant, Participant.id == Assignment.participant_id)
        .join(Plan, Plan.id == Assignment.plan_id)
        .join(Problem, Problem.id == Plan.problem_id)
        .join(StudyVersion, StudyVersion.id == Plan.study_version_id)
        .where(Participant.study_id == study.id, Assignment.status.in_(statuses))
        .order_by(Participant.id, Assignment.position, Label.step)
    ).all()
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(LABEL_COLUMNS)
    for problem, plan_key, participant, label, version, phase, status in rows:
        writer.writerow([problem, plan_key, participant, label.step, label.action, label.value, version, phase,
                         status, label.shown_at.isoformat(), label.labelled_at.isoformat(),
                         label.updated_at.isoformat(), label.changes])
    answers = session.execute(
        select(Participant.external_id, QuestionnaireAnswer, StudyVersion.number)
        .join(QuestionnaireAnswer, QuestionnaireAnswer.participant_id == Participant.id)
        .join(StudyVersion, StudyVersion.id == Participant.study_version_id)
        .where(Participant.study_id == study.id)
        .order_by(Participant.id, QuestionnaireAnswer.id)
    ).all()
    answers_out = io.StringIO()
    answer_writer = csv.writer(answers_out, lineterminator="\n")
    answer_writer.writerow(ANSWER_COLUMNS)
    for participant, answer, version in answers:
        answer_writer.writerow([participant, answer.question_id, answer.value, version, answer.answered_at.isoformat()])
    return Export(out.getvalue(), answers_out.getvalue(), len(rows), len(answers),
                  len({r[2] for r in rows} | {a[0] for a in answers}))
