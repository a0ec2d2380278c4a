"""One error hierarchy for the planning library.

Every error a user can cause by feeding bad input is a `PlannerError`; the CLI and the web app map
this one base class to exit status 2 / HTTP 4xx, so no traceback ever reaches a user for bad input.
"""

from __future__ import annotations


class PlannerError(Exception):
    """Base class of every error `planner` raises on bad input."""


class PDDLError(PlannerError):
    """A fault in a PDDL file, located by file, line and column (1-based)."""

    def __init__(self, message: str, file: str = "<string>", line: int = 0, column: int = 0) -> None:
        super().__init__(message)
        self.message = message
        self.file = file
        self.line = line
        self.column = column

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}: {self.message}"


class PDDLParseError(PDDLError):
    """The text is not well-formed PDDL (parentheses, tokens, section syntax)."""


class PDDLValidationError(PDDLError):
    """Well-formed PDDL that names something undefined or uses it wrongly (type, predicate, arity)."""


class PDDLUnsupportedError(PDDLError):
    """Valid PDDL that uses a feature outside the supported fragment (e.g. conditional effects)."""


class PlanFormatError(PlannerError):
    """A plan file that cannot be read, or names an action the task does not have."""

    def __init__(self, message: str, file: str = "<plan>", line: int = 0) -> None:
        super().__init__(message)
        self.message = message
        self.file = file
        self.line = line

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line else self.file
        return f"{where}: {self.message}"


class StudyError(PlannerError):
    """A study package that cannot be loaded; the message names the file and the faulty item."""


class MappingError(PlannerError):
    """An action mapping between M_H and M_R that is malformed or names unknown schemas."""


class ModelError(PlannerError):
    """A learned model that cannot be used: unknown format, foreign file, or mismatched M_H."""
