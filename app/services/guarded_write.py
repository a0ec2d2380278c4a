"""A step's "shown" and label in one statement, for a participant this process has served before.

`app.services.hot_path` reads the participant's assignments and leases, checks them in Python,
then writes: two statements, two round trips on PostgreSQL. Everything that check needs from
the database is a condition SQL can state, except the lease length, which comes from the
participant's study version and phase; those never change once the participant consented, and
an assignment's plan never changes either. So once `hot_path.target` has served a participant,
this process remembers their version and phase and the assignment's plan (`app.services.facts`),
and their next "shown" or label is one `INSERT ... SELECT ... WHERE <step_rules.RULES> ON CONFLICT
...` (the rules `hot_path.target` checks in Python, compiled from the same list): it writes exactly when `hot_path.target` would have let the write through, and returns no
row otherwise (a lease due, a lapsed or submitted plan, another stage, someone else's assignment,
another plan's form, a step not shown yet), having written nothing; the caller then takes the
two-statement path, which takes the full way where needed. The plan key and step are checked
against the remembered plan first, and anything odd about them also goes the two-statement way,
so its answers (and their order: "not yours" before "wrong plan") stay those of the full path.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import Integer, SmallInteger, String, and_, bindparam, literal, select
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.sql import ColumnElement

from app.db_direct import DirectConnection, DirectStatement
from app.models import Assignment, Label, Participant, StepShown, Study
from app.services import hot_path, step_rules
from app.services.facts import PlanFacts, VersionFacts, known

_STUDIES, _PARTICIPANTS, _ASSIGNMENTS, _SHOWN = (
    model.__table__.c for model in (Study, Participant, Assignment, StepShown))  # type: ignore[attr-defined]
_LABELS = Label.__table__.c  # type: ignore[attr-defined]


def _writable() -> ColumnElement[bool]:
    """SQL: `step_rules.RULES` for the assignment `:aid` of the participant with session `:token`
    in study `:slug`, leases renewed after `:renew_before`. (The form's plan key and step are
    checked against the remembered plan, in `_params`.)"""
    return and_(_STUDIES.slug == bindparam("slug"), _PARTICIPANTS.session_token == bindparam("token"),
                _ASSIGNMENTS.id == bindparam("aid", type_=Integer), step_rules.where(_PARTICIPANTS, _ASSIGNMENTS))


def _assignment_join():  # type: ignore[no-untyped-def]
    return (Study.__table__.join(Participant.__table__, _PARTICIPANTS.study_id == _STUDIES.id)
            .join(Assignment.__table__, _ASSIGNMENTS.participant_id == _PARTICIPANTS.id))


def _shown(insert):  # type: ignore[no-untyped-def]
    now = bindparam("now", type_=_SHOWN.first_shown_at.type)
    source = select(_ASSIGNMENTS.id, bindparam("step", type_=Integer), now, now).select_from(
        _assignment_join()).where(_writable())
    statement = insert(StepShown.__table__).from_select(["assignment_id", "step", "first_shown_at", "last_shown_at"],
                                                        source)
    return statement.on_conflict_do_update(index_elements=[_SHOWN.assignment_id, _SHOWN.step],
                                           set_={"last_shown_at": statement.excluded.last_shown_at}
                                           ).returning(_SHOWN.assignment_id)


def _label(insert):  # type: ignore[no-untyped-def]
    """`hot_path`'s label upsert, its source row also required to pass `_writable`."""
    stamp = bindparam("now", type_=_LABELS.labelled_at.type)
    source = select(_ASSIGNMENTS.id, _SHOWN.step, bindparam("action", type_=String),
                    bindparam("value", type_=SmallInteger), _SHOWN.first_shown_at, stamp, stamp,
                    literal(0, Integer)).select_from(
        _assignment_join().join(StepShown.__table__, and_(_SHOWN.assignment_id == _ASSIGNMENTS.id,
                                                          _SHOWN.step == bindparam("step", type_=Integer)))
    ).where(_writable())
    return hot_path.label_conflict(insert(Label.__table__).from_select(
        ["assignment_id", "step", "action", "value", "shown_at", "labelled_at", "updated_at", "changes"], source))


_SHOWN_ONCE = {"sqlite": DirectStatement(_shown(sqlite.insert)), "postgresql": DirectStatement(_shown(postgresql.insert))}
_LABEL_ONCE = {"sqlite": DirectStatement(_label(sqlite.insert)), "postgresql": DirectStatement(_label(postgresql.insert))}


def _params(connection: DirectConnection, *, slug: str, token: str, assignment_id: int, plan_key: str, step: int,
            now: datetime, idle_minutes: int | None) -> tuple[dict[str, object], PlanFacts] | None:
    """The statement's parameters, if this process knows the participant, the assignment's plan
    and its study version, and the form's plan key and step fit that plan."""
    engine = connection.engine
    who = known(engine, hot_path.participant_key(slug, token))
    plan_id = known(engine, hot_path.assignment_key(assignment_id))
    if who is None or plan_id is None:
        return None
    version: VersionFacts | None = known(engine, ("version", who[0]))
    plan: PlanFacts | None = known(engine, ("plan", plan_id))
    if version is None or plan is None or plan.key != plan_key or not 1 <= step <= len(plan.steps):
        return None
    return {"slug": slug, "token": token, "aid": assignment_id, "step": step, "now": now,
            "renew_before": hot_path.renew_before(version, who[1], now=now, idle_minutes=idle_minutes)}, plan


def record_shown(connection: DirectConnection, **request: object) -> bool:
    """Whether the step's "shown" was recorded (False: nothing written, take the two-statement way)."""
    found = _params(connection, **request)  # type: ignore[arg-type]
    if found is None:
        return False
    return bool(connection.execute(_SHOWN_ONCE[connection.dialect.name], found[0]))


def record_label(connection: DirectConnection, *, value: int, **request: object) -> int | None:
    """The value stored, or None: nothing written, take the two-statement way."""
    found = _params(connection, **request)  # type: ignore[arg-type]
    if found is None:
        return None
    params, plan = found
    step = int(params["step"])  # type: ignore[call-overload]
    rows = connection.execute(_LABEL_ONCE[connection.dialect.name],
                              params | {"value": value, "action": plan.steps[step - 1]})
    return int(rows[0][0]) if rows and rows[0][0] is not None else None
