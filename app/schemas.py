"""Pydantic schemas of what the platform answers in JSON, kept apart from the SQLAlchemy models.

A program driving the forms with `Accept: application/json` (or plan.js) gets these bodies; a
browser without JavaScript gets the pages and redirects instead.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict


class Schema(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class StepShownAck(Schema):
    """The server has recorded that the animation showed `step`."""

    step: int
    shown: Literal[True] = True


class LabelSaved(Schema):
    """The label of `step` is committed with `value` (1 explicable, 0 inexplicable)."""

    step: int
    value: Literal[0, 1]
    saved: Literal[True] = True


class ErrorBody(Schema):
    """Any refused request: a short title and a message saying what to do."""

    error: str
    detail: str


class Health(Schema):
    status: Literal["ok", "unavailable"]
    database: Literal["reachable", "unreachable"]
