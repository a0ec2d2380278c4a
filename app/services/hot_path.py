"""The common case of the two requests a participant makes most ("step shown", "label"), in a
few prebuilt Core statements.

A participant labelling a plan sends one "shown" and one label per step: about 85% of a launch's
requests. Through the ORM each cost seven statements and three loaded objects (the target query,
the lease renewal, the assignments' states, the step's row, the write, BEGIN and COMMIT), and
building and compiling those statements was most of the server's CPU per request. Here one
query reads the participant and all their assignments with their slots' leases; when that shows
the usual case (`app.services.step_rules`: labelling, the plan active, every position covered,
no lease due for renewal) the write follows at once: "shown" is one upsert, a label one read and one write. Anything
else (a lease due, a lapsed or completed plan, another stage, an id that is not theirs) returns
None before anything was written, and the caller takes the full path of `app.services.flow`,
which handles every case. The statements are built once: SQLAlchemy memoizes a statement
object's cache key, so executing one again skips building and compiling it.

Skipping the renewal is safe because a lease that needs none ends at least
`lease - RENEW_SLACK` from now: nobody can take the slot over before this transaction commits.

The statements run on a DBAPI connection of their own (`app.db_direct`), not through a Session:
SQLAlchemy's per-request objects around them cost more than the statements. The study version's
and the plan's facts come from the per-process cache; when one is not there yet the request
goes the full way, which loads it.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import Integer, SmallInteger, String, bindparam, case, literal, select
from sqlalchemy.dialects import postgresql, sqlite

from app.db_direct import DirectConnection, DirectStatement
from app.errors import Conflict
from app.models import Assignment, Label, Participant, PlanSlot, StepShown, Study
from app.services import step_rules
from app.services.assignment import RENEW_SLACK, AssignmentRules
from app.services.facts import PlanFacts, VersionFacts, known, remember


@dataclass(frozen=True)
class Target:
    """The participant's assignment a plan form is for, when the short path can serve it."""

    study_slug: str
    assignment_id: int
    plan: PlanFacts
    participant_id: int
    phase: str
    version: VersionFacts
    others_active: tuple[int, ...]  # the participant's other active assignments, in the order they come


_STUDIES, _PARTICIPANTS, _ASSIGNMENTS, _SLOTS, _SHOWN_TABLE = (
    model.__table__.c for model in (Study, Participant, Assignment, PlanSlot, StepShown))  # type: ignore[attr-defined]

# The participant (by study slug and session cookie) with every assignment and its slot's lease.
# Table columns, not ORM attributes: the statement then runs as plain Core (no ORM compile
# and result machinery), on the session's connection.
_TARGET = DirectStatement(
    select(_PARTICIPANTS.stage, _PARTICIPANTS.phase, _PARTICIPANTS.study_version_id, _ASSIGNMENTS.id,
           _ASSIGNMENTS.plan_id, _ASSIGNMENTS.position, _ASSIGNMENTS.status, _SLOTS.lease_expires_at,
           _SLOTS.completed_at, _SLOTS.id, _PARTICIPANTS.id)
    .select_from(Study.__table__)
    .join(Participant.__table__, _PARTICIPANTS.study_id == _STUDIES.id)
    .join(Assignment.__table__, _ASSIGNMENTS.participant_id == _PARTICIPANTS.id)
    .outerjoin(PlanSlot.__table__, _SLOTS.assignment_id == _ASSIGNMENTS.id)
    .where(_STUDIES.slug == bindparam("slug"), _PARTICIPANTS.session_token == bindparam("token"))
)


def _shown_upsert(insert):  # type: ignore[no-untyped-def]
    statement = insert(StepShown.__table__).values(
        assignment_id=bindparam("aid"), step=bindparam("step"),
        first_shown_at=bindparam("now", type_=_SHOWN_TABLE.first_shown_at.type),
        last_shown_at=bindparam("now", type_=_SHOWN_TABLE.last_shown_at.type))
    return statement.on_conflict_do_update(index_elements=[_SHOWN_TABLE.assignment_id, _SHOWN_TABLE.step],
                                           set_={"last_shown_at": statement.excluded.last_shown_at})


# The first time a step is shown is kept, the last one updated.
_SHOWN = {"sqlite": DirectStatement(_shown_upsert(sqlite.insert)),
          "postgresql": DirectStatement(_shown_upsert(postgresql.insert))}


def _label_upsert(insert):  # type: ignore[no-untyped-def]
    """Insert the label with the step's first-shown time; nothing when the step was never shown."""
    label = Label.__table__.c  # type: ignore[attr-defined]
    stamp = bindparam("now", type_=label.labelled_at.type)
    source = select(bindparam("aid", type_=Integer), bindparam("step", type_=Integer),
                    bindparam("action", type_=String), bindparam("value", type_=SmallInteger),
                    _SHOWN_TABLE.first_shown_at, stamp, stamp, literal(0, Integer)).where(
        _SHOWN_TABLE.assignment_id == bindparam("aid", type_=Integer),
        _SHOWN_TABLE.step == bindparam("step", type_=Integer))
    return label_conflict(insert(Label.__table__).from_select(
        ["assignment_id", "step", "action", "value", "shown_at", "labelled_at", "updated_at", "changes"], source))


def label_conflict(statement):  # type: ignore[no-untyped-def]
    """A label insert that, for a step labelled already, changes the value instead (counting the
    change and its time only when the value differs); it returns the value stored."""
    label = Label.__table__.c  # type: ignore[attr-defined]
    changed = label.value != statement.excluded.value
    return statement.on_conflict_do_update(
        index_elements=[label.assignment_id, label.step],
        set_={"value": statement.excluded.value,
              "updated_at": case((changed, statement.excluded.updated_at), else_=label.updated_at),
              "changes": label.changes + case((changed, 1), else_=0)},
    ).returning(label.value)


_LABEL = {"sqlite": DirectStatement(_label_upsert(sqlite.insert)),
          "postgresql": DirectStatement(_label_upsert(postgresql.insert))}


def participant_key(slug: str, token: str) -> tuple[str, str, str]:
    """The cache key of a participant's study version id and phase."""
    return ("participant", slug, token)


def assignment_key(assignment_id: int) -> tuple[str, int]:
    """The cache key of an assignment's plan id."""
    return ("assignment plan", assignment_id)


def renew_before(version: VersionFacts, phase: str, *, now: datetime, idle_minutes: int | None) -> datetime:
    """A lease ending before this is due for renewal (`step_rules`' `:renew_before`)."""
    lease = timedelta(minutes=AssignmentRules.of(version, phase, idle_minutes=idle_minutes).lease_minutes)
    return now + lease - min(RENEW_SLACK, lease / 2)


def target(connection: DirectConnection, *, slug: str, token: str, assignment_id: int, now: datetime,
           idle_minutes: int | None) -> Target | None:
    """The assignment, if the short path may write to it now; None sends the caller the full way."""
    rows = connection.execute(_TARGET, {"slug": slug, "token": token})
    mine = next((row for row in rows if row[3] == assignment_id), None)
    if mine is None:
        return None
    # Never changing once the participant consented: `app.services.guarded_write` uses them.
    remember(connection.engine, participant_key(slug, token), (mine[2], mine[1]))
    remember(connection.engine, assignment_key(assignment_id), mine[4])
    version: VersionFacts | None = known(connection.engine, ("version", mine[2]))
    plan: PlanFacts | None = known(connection.engine, ("plan", mine[4]))
    if version is None or plan is None:
        return None  # the full way loads them
    siblings = [({"id": row[3], "position": row[5], "status": row[6]},
                 {"id": row[9], "lease_expires_at": row[7], "completed_at": row[8]}) for row in rows]
    if not step_rules.hold({"stage": mine[0]}, siblings[rows.index(mine)][0], siblings,
                           renew_before=renew_before(version, mine[1], now=now, idle_minutes=idle_minutes)):
        return None  # the full way renews the lease, waits for a replacement, or says what is wrong
    others = sorted((row[5], row[3]) for row in rows if row[6] == "active" and row[3] != assignment_id)
    return Target(study_slug=slug, assignment_id=assignment_id, plan=plan, participant_id=mine[10], phase=mine[1],
                  version=version, others_active=tuple(aid for _, aid in others))


def record_shown(connection: DirectConnection, found: Target, *, step: int, now: datetime) -> None:
    """A unique-constraint race lost to a concurrent request reruns the full way (`run_direct_write`)."""
    connection.execute(_SHOWN[connection.dialect.name], {"aid": found.assignment_id, "step": step, "now": now})


def record_label(connection: DirectConnection, found: Target, *, step: int, value: int, now: datetime) -> int:
    """Store or change the step's label in one statement; the value stored."""
    rows = connection.execute(_LABEL[connection.dialect.name], {
        "aid": found.assignment_id, "step": step, "action": found.plan.steps[step - 1], "value": value,
        "now": now})
    if not rows or rows[0][0] is None:  # no "shown" row to take the time from
        raise Conflict(f"Step {step} has not been shown yet: play the animation up to it first.")
    return int(rows[0][0])
