"""A plan's submit, the usual case, in a few Core statements on a direct connection.

Through the ORM (`app.services.flow.submit_plan`) a submit was nine statements and eleven round
trips on PostgreSQL, a sixth of the database threads' time in a launch although only one request
in twenty is a submit. Its usual case is narrow: the participant labelled every step with the
plan page's script, so every label of the form is stored already with the same value, and the
step rules hold (`app.services.step_rules`, checked by `hot_path.target` on the same read: the
participant labelling, the plan active, no lease due, every position covered). Then the submit
writes nothing but the completion: the slot made permanent, the assignment completed and, after
the participant's last plan, their stage (the questionnaire, or completion with its code).

Anything else returns None before anything was written (a label to store or change, a missing
one, a plan not active any more) and the caller takes the full way, which writes the labels,
refuses what is wrong with the same answers as always, and handles a repeated submit. The writes
go in the full way's order (slot, assignment, participant), each guarded by its `WHERE` and
counted by `RETURNING`; one that finds its row changed by a concurrent request undoes them all
and sends the request the full way too.

Why the reads may run before the transaction: a lease that is not due ends at least
`lease - RENEW_SLACK` from now, so nobody takes the slot before this commits; the guarded writes
catch a concurrent submit of the same plan. The labels are read as the full way reads them (a
label changed by a concurrent label POST between this read and the commit is that POST's, on
either way). Which plan comes next is the `hot_path.target` read's: a concurrent submit of the
participant's other plan leaves both requests seeing the other plan active, as on the full way,
and the "no places" page then moves the participant on.
"""

from __future__ import annotations

from collections.abc import Mapping
from datetime import datetime

from sqlalchemy import bindparam, select, update

from app.db_direct import DirectConnection, DirectStatement
from app.models import Assignment, Label, Participant, PlanSlot
from app.services.assignment import COMPLETE_SLOT
from app.services.flow import completion_code, stage_after_plans
from app.services.hot_path import Target

_ASSIGNMENTS, _SLOTS, _LABELS, _PARTICIPANTS = (
    model.__table__.c for model in (Assignment, PlanSlot, Label, Participant))  # type: ignore[attr-defined]

_STORED = DirectStatement(select(_LABELS.step, _LABELS.value).where(_LABELS.assignment_id == bindparam("aid")))
# `assignment.complete_slot` and the status change of `flow.submit_plan`, each returning what it changed.
_COMPLETE_SLOT = DirectStatement(COMPLETE_SLOT.returning(_SLOTS.id))
_COMPLETE_ASSIGNMENT = DirectStatement(
    update(Assignment.__table__).where(_ASSIGNMENTS.id == bindparam("aid"), _ASSIGNMENTS.status == "active")
    .values(status="completed", completed_at=bindparam("now", type_=_ASSIGNMENTS.completed_at.type))
    .returning(_ASSIGNMENTS.id))
_TO_QUESTIONNAIRE = DirectStatement(
    update(Participant.__table__).where(_PARTICIPANTS.id == bindparam("pid"), _PARTICIPANTS.stage == "labelling")
    .values(stage="questionnaire").returning(_PARTICIPANTS.id))
_TO_COMPLETED = DirectStatement(
    update(Participant.__table__).where(_PARTICIPANTS.id == bindparam("pid"), _PARTICIPANTS.stage == "labelling")
    .values(stage="completed", completed_at=bindparam("now", type_=_PARTICIPANTS.completed_at.type),
            completion_code=bindparam("code", type_=_PARTICIPANTS.completion_code.type))
    .returning(_PARTICIPANTS.id))


def submit(connection: DirectConnection, found: Target, *, labels: Mapping[int, int], now: datetime) -> str | None:
    """Submit the plan `found` (its key checked, `labels` parsed against it): the address the
    participant goes to next, or None with nothing written (the full way answers)."""
    stored = dict(connection.execute(_STORED, {"aid": found.assignment_id}))
    if any(stored.get(step) != value for step, value in labels.items()):
        return None  # a label to store or change first
    if any(step not in stored for step in range(1, len(found.plan.steps) + 1)):
        return None  # the full way says which are missing
    connection.begin()
    params = {"aid": found.assignment_id, "now": now}
    if not connection.execute(_COMPLETE_SLOT, params) or not connection.execute(_COMPLETE_ASSIGNMENT, params):
        return None  # changed meanwhile (a concurrent submit, the slot given away): undone
    base = f"/s/{found.study_slug}"
    if found.others_active:
        return f"{base}/plans/{found.others_active[0]}"
    if stage_after_plans(found.version, found.phase) == "questionnaire":
        moved, url = connection.execute(_TO_QUESTIONNAIRE, {"pid": found.participant_id}), f"{base}/questionnaire"
    else:
        moved, url = connection.execute(_TO_COMPLETED, {"pid": found.participant_id, "now": now,
                                                        "code": completion_code(found.version)}), f"{base}/done"
    return url if moved else None
