"""FastAPI dependencies and the participant cookies, as the routes use them.

None of these touches the database: a dependency that queried would be a thread-pool hop of
its own, holding a connection while the request waits for the next hop (the launch-day pool
exhaustion). The routes reach the database through `Database.run` once per request.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request
from fastapi.responses import Response

from app.config import Settings
from app.db import Database
from app.ratelimit import RateLimit

VISITOR_COOKIE = "explicable_visitor"
COOKIE_MAX_AGE = 60 * 60 * 24 * 90


def participant_cookie(slug: str) -> str:
    return f"explicable_p_{slug}"


@dataclass
class Limits:
    """The per-address limits of one server process (see `app.ratelimit`)."""

    new_participants: RateLimit
    resume_failures: RateLimit

    @classmethod
    def of(cls, settings: Settings) -> Limits:
        window = settings.new_participants_window_minutes * 60
        return cls(
            new_participants=RateLimit(
                settings.new_participants_per_address, window,
                "Too many new participants came from your network address in a short time. Please try "
                "again later; if your whole lab shares one address, ask the researcher to raise the limit."),
            resume_failures=RateLimit(
                10, 15 * 60, "Too many attempts with resume codes from your network address. Wait a few "
                "minutes, then enter the code exactly as your study pages show it."),
        )


# The participant routes, which take most of a launch's requests, read these directly: each
# FastAPI dependency is solved per request, and the two they used were a tenth of a label's CPU.
def settings_of(request: Request) -> Settings:
    return request.app.state.settings  # type: ignore[no-any-return]


def database(request: Request) -> Database:
    return request.app.state.db  # type: ignore[no-any-return]


def limits_of(request: Request) -> Limits:
    return request.app.state.limits  # type: ignore[no-any-return]


# The console's dependencies. `async def` although they await nothing: FastAPI runs a plain
# `def` dependency in the thread pool, one hop (and a wait for a free thread) per request.
async def get_settings(request: Request) -> Settings:
    return settings_of(request)


async def get_database(request: Request) -> Database:
    return database(request)


SettingsDep = Annotated[Settings, Depends(get_settings)]
DatabaseDep = Annotated[Database, Depends(get_database)]


def session_token(request: Request, slug: str) -> str | None:
    """The participant session cookie of this study, as sent (checked by the services)."""
    return request.cookies.get(participant_cookie(slug))


def client_address(request: Request) -> str:
    """The client's address (behind a trusted proxy, uvicorn's proxy headers have set it)."""
    return request.client.host if request.client else "unknown"


def set_cookie(response: Response, settings: Settings, name: str, value: str, *, path: str = "/") -> None:
    """HttpOnly, SameSite=Lax, and Secure whenever ENVIRONMENT=production: behind a TLS proxy the
    request itself arrives over plain HTTP, so its scheme cannot decide."""
    response.set_cookie(name, value, max_age=COOKIE_MAX_AGE, path=path, httponly=True, samesite="lax",
                        secure=settings.is_production)


def set_participant_cookie(response: Response, settings: Settings, slug: str, token: str) -> None:
    set_cookie(response, settings, participant_cookie(slug), token, path=f"/s/{slug}")
