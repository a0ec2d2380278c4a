"""When a step's "shown" or label may be written the short way: the rules, stated once.

Two paths write a step without the full way of `app.services.flow`: `hot_path.target` reads the
participant's assignments and checks them in Python, `guarded_write` puts the same checks in
the `WHERE` of its one statement. Written out twice, a rule changed in one place and forgotten
in the other would let one path write what the other refuses. So the rules are data (`RULES`,
a few comparisons and "none of the participant's assignments such that ..."), and each path is
built from them: `hold` evaluates them on the rows `hot_path` read, `where` compiles them into
SQL. A rule that does not hold sends the request the full way, which renews leases, waits for a
replacement plan or says what is wrong.

Only what both evaluations agree on is offered: no `Not` of a comparison (SQL's NULL would make
it unknown where Python says True); a comparison with a missing (NULL) value is false in both.
"""

from __future__ import annotations

import operator
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

from sqlalchemy import and_, bindparam, exists, literal_column, or_, select
from sqlalchemy.sql import ColumnElement

from app.models import Assignment, PlanSlot

Row = Mapping[str, Any]
# Python: table name -> row; under SIBLINGS the participant's (assignment row, slot row) pairs.
Scope = Mapping[str, Any]
# SQL: table name -> its columns (`table.c`).
Tables = Mapping[str, Any]
SIBLINGS = "siblings"


class Expr:
    """A condition or value both paths evaluate."""

    def holds(self, scope: Scope, params: Mapping[str, Any]) -> Any:
        raise NotImplementedError

    def sql(self, tables: Tables) -> Any:
        raise NotImplementedError


@dataclass(frozen=True)
class Col(Expr):
    table: str
    name: str

    def holds(self, scope: Scope, params: Mapping[str, Any]) -> Any:
        row = scope[self.table]
        return None if row is None else row[self.name]

    def sql(self, tables: Tables) -> Any:
        return tables[self.table][self.name]


@dataclass(frozen=True)
class Param(Expr):
    """A value the caller gives (`:name` in SQL), typed like the column it is compared with."""

    name: str


_WORD = re.compile(r"[a-z_]+")


def _constant(value: Any, column: Any) -> Any:
    """A rule's constant as SQL text, not a parameter: PostgreSQL then plans the statement once
    per connection (a generic plan matches the custom ones only when it sees the states it
    compares with), and it can use the partial index on lapsed assignments. The constants are
    the code's own state names, so the quoting cannot be wrong."""
    if not isinstance(value, str) or not _WORD.fullmatch(value):
        raise TypeError(f"a rule compares with a state name, not {value!r}")
    return literal_column(f"'{value}'", type_=column.type)


def _operands(left: Expr, right: Expr | Any, tables: Tables) -> tuple[Any, Any]:
    column = left.sql(tables)
    if isinstance(right, Param):
        return column, bindparam(right.name, type_=column.type)
    return column, right.sql(tables) if isinstance(right, Expr) else _constant(right, column)


def _value(right: Expr | Any, scope: Scope, params: Mapping[str, Any]) -> Any:
    if isinstance(right, Param):
        return params[right.name]
    return right.holds(scope, params) if isinstance(right, Expr) else right


@dataclass(frozen=True)
class Compare(Expr):
    """`left op right` (`op`: `operator.eq`, `ne` or `lt`, which apply alike to Python values and
    to SQLAlchemy columns); false in both ways when either side is missing (NULL)."""

    left: Col
    right: Expr | Any
    op: Callable[[Any, Any], Any]

    def holds(self, scope: Scope, params: Mapping[str, Any]) -> bool:
        a, b = self.left.holds(scope, params), _value(self.right, scope, params)
        return a is not None and b is not None and bool(self.op(a, b))

    def sql(self, tables: Tables) -> ColumnElement[bool]:
        return self.op(*_operands(self.left, self.right, tables))  # type: ignore[no-any-return]


Eq = partial(Compare, op=operator.eq)
Ne = partial(Compare, op=operator.ne)
Lt = partial(Compare, op=operator.lt)


@dataclass(frozen=True)
class IsNull(Expr):
    column: Col

    def holds(self, scope: Scope, params: Mapping[str, Any]) -> bool:
        return self.column.holds(scope, params) is None

    def sql(self, tables: Tables) -> ColumnElement[bool]:
        return self.column.sql(tables).is_(None)  # type: ignore[no-any-return]


@dataclass(frozen=True)
class AllOf(Expr):
    parts: tuple[Expr, ...]

    def holds(self, scope: Scope, params: Mapping[str, Any]) -> bool:
        return all(part.holds(scope, params) for part in self.parts)

    def sql(self, tables: Tables) -> ColumnElement[bool]:
        return and_(*(part.sql(tables) for part in self.parts))


@dataclass(frozen=True)
class AnyOf(AllOf):
    def holds(self, scope: Scope, params: Mapping[str, Any]) -> bool:
        return any(part.holds(scope, params) for part in self.parts)

    def sql(self, tables: Tables) -> ColumnElement[bool]:
        return or_(*(part.sql(tables) for part in self.parts))


@dataclass(frozen=True)
class NoneOf(Expr):
    """No assignment of the participant (as table `name`, with `slot` its plan slot as
    `name + "_slot"`) such that `where` holds."""

    name: str
    where: Expr
    slot: bool = False

    def holds(self, scope: Scope, params: Mapping[str, Any]) -> bool:
        slot = self.name + "_slot"
        return not any(self.where.holds({**scope, self.name: assignment, slot: plan_slot}, params)
                       for assignment, plan_slot in scope[SIBLINGS])

    def sql(self, tables: Tables) -> ColumnElement[bool]:
        other = Assignment.__table__.alias(self.name)  # type: ignore[attr-defined]
        inner, source, own = {**tables, self.name: other.c}, other, [other]
        if self.slot:
            slot = PlanSlot.__table__.alias(self.name + "_slot")  # type: ignore[attr-defined]
            inner[self.name + "_slot"] = slot.c
            source, own = other.outerjoin(slot, slot.c.assignment_id == other.c.id), [other, slot]
        # Correlated to every enclosing table (the participant two levels up, too).
        found = select(other.c.id).select_from(source).where(
            other.c.participant_id == tables["participant"]["id"], self.where.sql(inner)).correlate_except(*own)
        return ~exists(found)


@dataclass(frozen=True)
class Rule:
    """One condition of the short way, with why it is one."""

    why: str
    condition: Expr


def _lease_due(name: str) -> Expr:
    slot = name + "_slot"
    return AllOf((Eq(Col(name, "status"), "active"), AnyOf((
        IsNull(Col(slot, "id")),
        AllOf((IsNull(Col(slot, "completed_at")), AnyOf((
            IsNull(Col(slot, "lease_expires_at")), Lt(Col(slot, "lease_expires_at"), Param("renew_before"))))))))))


# The tables: "participant", "assignment" (the form's), and the participant's other assignments
# as `NoneOf` names them. `renew_before`: a lease ending before it is due for renewal.
RULES: tuple[Rule, ...] = (
    Rule("the participant is labelling (not consenting, done, or out of places)",
         Eq(Col("participant", "stage"), "labelling")),
    Rule("the form's assignment is active (not submitted, not given away)",
         Eq(Col("assignment", "status"), "active")),
    Rule("no active assignment's lease is due for renewal (or its slot gone): `refresh_leases` does that",
         NoneOf("other", _lease_due("other"), slot=True)),
    Rule("every position has a plan that is not lapsed: a lapsed one awaits its replacement",
         NoneOf("lapsed", AllOf((Eq(Col("lapsed", "status"), "lapsed"), NoneOf("cover", AllOf((
             Eq(Col("cover", "position"), Col("lapsed", "position")), Ne(Col("cover", "status"), "lapsed")))))))),
)


def hold(participant: Row, assignment: Row, siblings: Sequence[tuple[Row, Row | None]], *,
         renew_before: Any, rules: Sequence[Rule] = RULES) -> bool:
    """Whether every rule holds, on rows read already (`siblings`: every assignment of the
    participant, the form's included, with its slot or None)."""
    scope = {"participant": participant, "assignment": assignment, SIBLINGS: siblings}
    params = {"renew_before": renew_before}
    return all(rule.condition.holds(scope, params) for rule in rules)


def where(participant: Any, assignment: Any, *, rules: Sequence[Rule] = RULES) -> ColumnElement[bool]:
    """The rules as one SQL condition on the participant and assignment tables' columns, with
    the parameter `:renew_before`."""
    tables = {"participant": participant, "assignment": assignment}
    return and_(*(rule.condition.sql(tables) for rule in rules))
