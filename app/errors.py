"""The web platform's one error hierarchy; `app.main` maps it to HTTP in one handler.

Each error carries the status it means and a message written for the participant (or the program
driving the forms): what went wrong and what to do. Raising one anywhere before the commit leaves
the database unchanged, because every write is a single transaction.
"""

from __future__ import annotations


class AppError(Exception):
    status_code = 400
    title = "Request not accepted"

    def __init__(self, message: str | None = None) -> None:
        super().__init__(message or self.default_message())
        self.message = message or self.default_message()

    def default_message(self) -> str:
        return self.title


class NotFound(AppError):
    status_code = 404
    title = "Not found"


class Forbidden(AppError):
    status_code = 403
    title = "Not allowed"


class FormForged(Forbidden):
    title = "Form not accepted"

    def default_message(self) -> str:
        return ("This form did not come from your session here. Reload the page and try again "
                "(this site needs cookies to keep your place).")


class FormExpired(Forbidden):
    title = "Form expired"

    def default_message(self) -> str:
        return "This form has expired. Reload the page to continue; nothing was lost."


class Conflict(AppError):
    """The request contradicts what is stored (e.g. changing an already submitted answer)."""

    status_code = 409
    title = "Already recorded"


class InvalidInput(AppError):
    status_code = 422
    title = "Please check your answers"


class StudyUnavailable(AppError):
    status_code = 410
    title = "Study not available"
