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


class NoSession(Forbidden):
    """No participant session for this study in this browser; GET pages redirect to the link."""

    title = "Session not found"

    def __init__(self, slug: str) -> None:
        super().__init__("Your session for this study was not found. Open your study link again to continue.")
        self.slug = slug


class PayloadTooLarge(AppError):
    status_code = 413
    title = "Request too large"


class TooManyRequests(AppError):
    """A per-address limit was reached (new participants, resume attempts)."""

    status_code = 429
    title = "Too many attempts"

    def __init__(self, message: str, *, retry_after: int) -> None:
        super().__init__(message)
        self.retry_after = retry_after


class DatabaseBusy(AppError):
    """The database could not take the request in time (saturated, locked or not answering).

    Answered at once with 503 and `Retry-After` rather than after a long wait: nothing of the
    request was written, and the same form can be sent again.
    """

    status_code = 503
    title = "Busy, please retry"
    retry_after = 2

    def default_message(self) -> str:
        return ("The study server is very busy right now and did not save this request. Nothing was lost: "
                "wait a few seconds and try again (reload the page or press the button again).")
