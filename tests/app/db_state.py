"""The contents of some tables in one statement: the attack tests compare the database before
and after each of their ~1,000 requests, and one round trip a comparison (instead of a query a
table through an ORM session) is what keeps those tests to seconds on PostgreSQL.

Each table's chosen columns become one string, its rows in id order; `count(*)` rides along so
that an added or removed row shows even where the columns are all NULL.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from typing import Any

from sqlalchemy import Engine, Select, String, cast, func, literal, select
from sqlalchemy.dialects.postgresql import aggregate_order_by
from sqlalchemy.orm import InstrumentedAttribute
from sqlalchemy.sql.elements import ColumnElement

Columns = Sequence[InstrumentedAttribute[object]]


def _row_text(columns: Columns) -> ColumnElement[str]:
    text: ColumnElement[str] = literal("")
    for column in columns:
        text = text + "|" + func.coalesce(cast(column, String), "<null>")
    return text


def _table_text(columns: Columns, postgresql: bool) -> ColumnElement[str]:
    """`count|row;row;...` of the table holding `columns`, rows ordered by the table's id."""
    table = columns[0].class_
    rows = _row_text(columns)
    if postgresql:
        joined = func.string_agg(rows, aggregate_order_by(literal(";"), table.id))
        inner = select(func.count().label("n"), joined.label("rows")).select_from(table)
    else:
        # SQLite's group_concat keeps the order of an ordered subquery it reads (an aggregate
        # over a subquery with ORDER BY is never flattened); it has no ORDER BY of its own before 3.44.
        ordered = select(rows.label("row")).order_by(table.id).subquery()
        inner = select(func.count().label("n"), func.group_concat(ordered.c.row, ";").label("rows"))
    sub = inner.subquery()
    return select(cast(sub.c.n, String) + ":" + func.coalesce(sub.c.rows, "")).scalar_subquery()


@cache
def _statement(tables: tuple[tuple[InstrumentedAttribute[object], ...], ...], dialect: str) -> Select[Any]:
    # Built and compiled once: building this statement costs more than running it.
    return select(*(_table_text(columns, dialect == "postgresql") for columns in tables))


def table_contents(engine: Engine, tables: Sequence[Columns]) -> tuple[str, ...]:
    """One string a table of `tables` (each given as the columns to compare, of one model)."""
    statement = _statement(tuple(tuple(columns) for columns in tables), engine.dialect.name)
    with engine.connect() as connection:
        return tuple(connection.execute(statement).one())
