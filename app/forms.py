"""What a request carried, checked before anything else runs: forms, numbers, duplicate fields.

A form field or query parameter given twice is refused (422) everywhere: a check that reads a
dict (`label-1=0&label-1=1`) silently keeps one value and can never fire. Numbers are ASCII
digits only: Python's `int()` also takes "²", Arabic-Indic digits, "1_0" and " 1 ", and
`"1.0"` is not a step. The body size is limited by `BodyLimit` in `app.main`.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from urllib.parse import parse_qsl

from fastapi import Request

from app.errors import InvalidInput

_DIGITS = re.compile(r"[0-9]{1,50}")
URLENCODED = "application/x-www-form-urlencoded"


def unique_fields(pairs: Iterable[tuple[str, object]], *, where: str) -> dict[str, str]:
    """The pairs as a dict of text values; a repeated name or a file upload is a 422."""
    fields: dict[str, str] = {}
    for name, value in pairs:
        if not isinstance(value, str):
            raise InvalidInput(f"{name[:80]}: this form takes no files.")
        if name in fields:
            raise InvalidInput(f"{name[:80]} was sent twice; each {where} field is sent once.")
        fields[name] = value
    return fields


async def read_form(request: Request) -> dict[str, str]:
    """The request's form fields, each name at most once.

    A urlencoded body (every form of the participant pages) is split here, as Starlette's
    parser would (names and values percent-decoded as UTF-8 from the body's bytes) at a
    fraction of its cost per request; multipart bodies go through Starlette."""
    if request.headers.get("content-type", "").split(";", 1)[0].strip().lower() == URLENCODED:
        try:
            body = await request.body()
        except RuntimeError:  # "Stream consumed": a dependency parsed the form already; use its copy
            pass
        else:
            return unique_fields(parse_qsl(body.decode("latin-1"), keep_blank_values=True), where="form")
    form = await request.form()
    try:
        return unique_fields(form.multi_items(), where="form")
    finally:
        await form.close()


def query_fields(request: Request) -> dict[str, str]:
    """The query parameters, each name at most once."""
    return unique_fields(request.query_params.multi_items(), where="query")


def whole_number(raw: str | None, name: str) -> int:
    """An ASCII-digit field as an int (at most 50 digits: a huge id is "not found" later, not an
    error here); anything else is a 422."""
    if raw is None or _DIGITS.fullmatch(raw) is None:
        shown = "" if raw is None else f", not {raw[:20]!r}"
        raise InvalidInput(f"{name} must be a whole number written with the digits 0-9{shown}.")
    return int(raw)


def optional_whole_number(raw: str | None, name: str) -> int | None:
    return None if raw in (None, "") else whole_number(raw, name)


_DECIMAL = re.compile(r"[0-9]{1,9}(\.[0-9]{1,9})?")


def optional_decimal(raw: str | None, name: str, *, low: float, high: float) -> float | None:
    """A non-negative decimal written with ASCII digits and at most one point, within [low, high]."""
    if raw in (None, ""):
        return None
    if _DECIMAL.fullmatch(raw) is None or not low <= float(raw) <= high:
        raise InvalidInput(f"{name} must be a number from {low:g} to {high:g} written with the digits 0-9 "
                           f"and a point, not {raw[:20]!r}.")
    return float(raw)


def choice(raw: str | None, name: str, allowed: Iterable[str]) -> str:
    """A field that must be one of `allowed` (a select's options)."""
    options = list(allowed)
    if raw not in options:
        raise InvalidInput(f"{name} must be one of {', '.join(options)}.")
    return raw
