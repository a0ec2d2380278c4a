"""Dependencies of the console routes: who is logged in, what their role allows, form tokens.

The console's cookie is its own (`explicable_admin`, path /admin, HttpOnly, SameSite=Lax, Secure
in production or behind HTTPS), separate from the participants' cookies. A route that takes
`ResearcherDep` runs only for a logged-in account (anyone else is sent to the login page);
`AdminDep` also requires the admin role (a researcher gets 403). The `...FormDep` variants check
the form's CSRF token, bound to the login session, before the route body can change anything.
"""

from __future__ import annotations

from typing import Annotated
from urllib.parse import quote

from fastapi import Depends, Request

from app.deps import DatabaseDep, SettingsDep
from app.errors import AppError, Forbidden
from app.models import utcnow
from app.security import check_form_token, issue_form_token
from app.services.accounts import UserView, session_user

ADMIN_COOKIE = "explicable_admin"
LOGIN_NONCE_COOKIE = "explicable_admin_login"


class LoginRequired(AppError):
    """No console login in this browser: pages redirect to the login page (see `app.routes.admin`)."""

    status_code = 401
    title = "Login required"

    def __init__(self, next_url: str) -> None:
        super().__init__("Log in to the console to see this page.")
        self.next_url = next_url


def login_url(next_url: str | None = None) -> str:
    return "/admin/login" + (f"?next={quote(next_url, safe='/')}" if next_url else "")


def secure_cookies(request: Request, settings: SettingsDep) -> bool:
    return settings.environment == "production" or request.url.scheme == "https"


async def current_user(request: Request, db: DatabaseDep) -> UserView:
    """The logged-in account, read in one short `db.run` (no connection held across the request)."""
    user = await db.run(session_user, token=request.cookies.get(ADMIN_COOKIE), now=utcnow())
    if user is None:
        raise LoginRequired(request.url.path if request.method in ("GET", "HEAD") else "/admin")
    return user


ResearcherDep = Annotated[UserView, Depends(current_user)]


async def admin_user(user: ResearcherDep) -> UserView:
    if not user.is_admin:
        raise Forbidden("Your account is a researcher's: it can read and export studies; changing them "
                        "takes an admin account.")
    return user


AdminDep = Annotated[UserView, Depends(admin_user)]


def form_token(request: Request, settings: SettingsDep) -> str:
    """The CSRF token for the console's forms in this login session."""
    return issue_form_token(settings.secret_key, "admin|" + (request.cookies.get(ADMIN_COOKIE) or ""))


async def _check_form(request: Request, settings: SettingsDep) -> None:
    form = await request.form()
    token = form.get("csrf")
    check_form_token(settings.secret_key, "admin|" + (request.cookies.get(ADMIN_COOKIE) or ""),
                     token if isinstance(token, str) else None, max_age=settings.csrf_max_age_seconds)


async def checked_admin_form(request: Request, user: AdminDep, settings: SettingsDep) -> UserView:
    await _check_form(request, settings)
    return user


async def checked_researcher_form(request: Request, user: ResearcherDep, settings: SettingsDep) -> UserView:
    await _check_form(request, settings)
    return user


AdminFormDep = Annotated[UserView, Depends(checked_admin_form)]
ResearcherFormDep = Annotated[UserView, Depends(checked_researcher_form)]
