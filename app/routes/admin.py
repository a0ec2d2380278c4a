"""The researchers' and admins' console under /admin: login, the studies, one study's live
dashboard, the human model from the collected answers, exports and package import.

Routes only route: every read and write is a call into `app.services` that hands back a typed
view; the role is a dependency (`ResearcherDep` reads, `AdminDep` changes), and every form's
CSRF token is checked by a `...FormDep` before the body runs. A page asked for by htmx (the
dashboard's polling) gets one block of the same template.
"""

from __future__ import annotations

from datetime import timedelta
from typing import Annotated

from fastapi import APIRouter, FastAPI, File, Form, Path, Query, Request, UploadFile
from fastapi.responses import RedirectResponse, Response

from app.admin_deps import (
    ADMIN_COOKIE,
    LOGIN_NONCE_COOKIE,
    AdminFormDep,
    LoginRequired,
    ResearcherDep,
    ResearcherFormDep,
    form_token,
    login_url,
    secure_cookies,
)
from app.deps import DatabaseDep, SettingsDep
from app.errors import InvalidInput
from app.security import check_form_token, issue_form_token, new_secret
from app.services import accounts, dashboard, human_models, study_admin, zip_import
from app.services.accounts import UserView
from app.services.export import ExportOptions, export_zip
from app.templating import is_htmx, render

router = APIRouter(prefix="/admin")

Slug = Annotated[str, Path(max_length=100, pattern=r"^[A-Za-z0-9_-]+$")]
MAX_UPLOAD_BYTES = 20 * 1024 * 1024


def _see_other(url: str) -> RedirectResponse:
    return RedirectResponse(url, status_code=303)


def _page(request: Request, settings: SettingsDep, user: UserView | None, template: str,
          context: dict[str, object], *, status_code: int = 200, block: str | None = None) -> Response:
    values = {"user": user, "csrf": form_token(request, settings) if user else None, **context}
    response = render(request, f"admin/{template}", values, status_code=status_code, block=block)
    response.headers["Cache-Control"] = "no-store"
    return response


def _safe_next(next_url: str | None) -> str:
    """Only a path inside the console: never an open redirect."""
    if next_url and next_url.startswith("/admin") and not next_url.startswith("//") and "\\" not in next_url:
        return next_url
    return "/admin"


# --- login and logout --------------------------------------------------------------------------


def _login_page(request: Request, settings: SettingsDep, *, next_url: str, email: str = "",
                error: str | None = None, status_code: int = 200, retry_after: int | None = None) -> Response:
    nonce = request.cookies.get(LOGIN_NONCE_COOKIE) or new_secret()
    response = render(request, "admin/login.html", {
        "user": None, "next": next_url, "email": email, "error": error,
        "csrf": issue_form_token(settings.secret_key, "login|" + nonce)}, status_code=status_code)
    response.set_cookie(LOGIN_NONCE_COOKIE, nonce, max_age=3600, path="/admin", httponly=True, samesite="lax",
                        secure=secure_cookies(request, settings))
    response.headers["Cache-Control"] = "no-store"
    if retry_after is not None:
        response.headers["Retry-After"] = str(retry_after)
    return response


@router.get("/login")
async def login_form(request: Request, settings: SettingsDep,
               next: Annotated[str | None, Query(max_length=500)] = None) -> Response:  # noqa: A002
    return _login_page(request, settings, next_url=_safe_next(next))


@router.post("/login")
async def login(request: Request, db: DatabaseDep, settings: SettingsDep,
          email: Annotated[str, Form(max_length=254)] = "", password: Annotated[str, Form(max_length=1024)] = "",
          csrf: Annotated[str, Form(max_length=200)] = "",
          next: Annotated[str, Form(max_length=500)] = "/admin") -> Response:  # noqa: A002
    check_form_token(settings.secret_key, "login|" + (request.cookies.get(LOGIN_NONCE_COOKIE) or ""), csrf,
                     max_age=settings.csrf_max_age_seconds)
    policy = accounts.LoginPolicy(account_failures=settings.login_failures_per_account,
                                  address_failures=settings.login_failures_per_address,
                                  window=timedelta(seconds=settings.login_window_seconds))
    address = request.client.host if request.client else "unknown"
    outcome = await db.run(accounts.login, email=email, password=password, address=address, policy=policy)
    target = _safe_next(next)
    if outcome.retry_after is not None:
        error = accounts.LoginLocked(outcome.retry_after).message
        return _login_page(request, settings, next_url=target, email=email, error=error, status_code=429,
                           retry_after=outcome.retry_after)
    if outcome.token is None:
        return _login_page(request, settings, next_url=target, email=email,
                           error=accounts.LoginRefused().message, status_code=401)
    response = _see_other(target)
    response.set_cookie(ADMIN_COOKIE, outcome.token, max_age=int(accounts.SESSION_LIFETIME.total_seconds()),
                        path="/admin", httponly=True, samesite="lax", secure=secure_cookies(request, settings))
    response.delete_cookie(LOGIN_NONCE_COOKIE, path="/admin")
    return response


@router.post("/logout")
async def logout(request: Request, user: ResearcherFormDep, db: DatabaseDep) -> Response:
    await db.run(accounts.end_session, token=request.cookies.get(ADMIN_COOKIE))
    response = _see_other("/admin/login")
    response.delete_cookie(ADMIN_COOKIE, path="/admin")
    return response


# --- studies -----------------------------------------------------------------------------------


@router.get("")
async def studies(request: Request, user: ResearcherDep, db: DatabaseDep, settings: SettingsDep) -> Response:
    return _page(request, settings, user, "studies.html", {"studies": await db.run(dashboard.study_list)})


@router.post("/import")
async def import_package(request: Request, user: AdminFormDep, db: DatabaseDep, settings: SettingsDep,
                   package: Annotated[UploadFile, File()]) -> Response:
    if package.size is not None and package.size > MAX_UPLOAD_BYTES:
        raise InvalidInput(f"{package.filename}: the upload is larger than {MAX_UPLOAD_BYTES} bytes. "
                           "Nothing was imported.")
    result = await db.run(zip_import.import_zip, stream=package.file, filename=package.filename or "package.zip")
    return _page(request, settings, user, "studies.html", {
        "studies": await db.run(dashboard.study_list), "imported": result})


@router.get("/studies/{slug}")
async def study_dashboard(request: Request, slug: Slug, user: ResearcherDep, db: DatabaseDep,
                          settings: SettingsDep) -> Response:
    view = await db.run(dashboard.dashboard, slug=slug)
    return _page(request, settings, user, "dashboard.html", {"d": view},
                 block="live" if is_htmx(request) else None)


@router.get("/studies/{slug}/live")
async def study_live(request: Request, slug: Slug, user: ResearcherDep, db: DatabaseDep,
                     settings: SettingsDep) -> Response:
    """The dashboard's changing part, polled by htmx."""
    return _page(request, settings, user, "dashboard.html", {"d": await db.run(dashboard.dashboard, slug=slug)},
                 block="live")


@router.post("/studies/{slug}/open")
async def open_study(slug: Slug, user: AdminFormDep, db: DatabaseDep,
                     state: Annotated[str, Form(pattern="^(open|closed)$")]) -> Response:
    await db.run(study_admin.open_or_close, slug=slug, is_open=state == "open")
    return _see_other(f"/admin/studies/{slug}")


@router.post("/studies/{slug}/phase")
async def switch_phase(slug: Slug, user: AdminFormDep, db: DatabaseDep,
                       phase: Annotated[str, Form(pattern="^(train|test)$")]) -> Response:
    await db.run(study_admin.switch_phase, slug=slug, phase=phase)
    return _see_other(f"/admin/studies/{slug}")


# --- the human model ---------------------------------------------------------------------------


@router.get("/studies/{slug}/human-model")
async def human_model(request: Request, slug: Slug, user: ResearcherDep, db: DatabaseDep,
                      settings: SettingsDep) -> Response:
    """The M_H the collected answers imply, as diffs, with the approve button for admins."""
    proposal, versions = await db.run(human_models.review, slug=slug)
    return _page(request, settings, user, "human_model.html", {"p": proposal, "versions": versions})


@router.post("/studies/{slug}/human-model")
async def approve_human_model(slug: Slug, user: AdminFormDep, db: DatabaseDep,
                              reviewed: Annotated[str, Form(pattern="^[0-9a-f]{64}$")]) -> Response:
    version = await db.run(human_models.approve_proposal, slug=slug, reviewed_sha256=reviewed, approver=user,
                           approver_name=user.email)
    return _see_other(f"/admin/studies/{slug}/human-models/{version.number}")


@router.get("/studies/{slug}/human-models/{number}")
async def human_model_version(request: Request, slug: Slug, number: Annotated[int, Path(ge=1, le=1_000_000)],
                              user: ResearcherDep, db: DatabaseDep, settings: SettingsDep) -> Response:
    version = await db.run(human_models.get_version, slug=slug, number=number)
    return _page(request, settings, user, "human_model_version.html", {"slug": slug, "v": version})


@router.get("/studies/{slug}/human-models/{number}/pddl")
async def human_model_pddl(slug: Slug, number: Annotated[int, Path(ge=1, le=1_000_000)], user: ResearcherDep,
                           db: DatabaseDep) -> Response:
    version = await db.run(human_models.get_version, slug=slug, number=number)
    return Response(version.pddl, media_type="text/plain; charset=utf-8", headers={
        "Content-Disposition": f'attachment; filename="{slug}-human-model-v{number}.pddl"'})


# --- exports -----------------------------------------------------------------------------------


@router.get("/studies/{slug}/export")
async def export(slug: Slug, user: ResearcherDep, db: DatabaseDep,
           phase: Annotated[str | None, Query(pattern="^(train|test|)$")] = None,
           version: Annotated[int | None, Query(ge=1, le=1_000_000)] = None,
           prolific_ids: Annotated[bool, Query()] = False) -> Response:
    """The study's data as one zip (see `app.services.export`)."""
    data = await db.run(export_zip, slug=slug, options=ExportOptions(
        phase=phase or None, version=version, prolific_ids=prolific_ids))
    suffix = f"-{phase}" if phase else ""
    return Response(data, media_type="application/zip", headers={
        "Content-Disposition": f'attachment; filename="{slug}{suffix}-export.zip"', "Cache-Control": "no-store"})


# --- wiring ------------------------------------------------------------------------------------


async def _login_redirect(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, LoginRequired)
    if is_htmx(request):
        return Response(status_code=401, headers={"HX-Redirect": login_url(exc.next_url)})
    if "application/json" in request.headers.get("accept", ""):
        from app.main import handle_error

        return await handle_error(request, exc)
    return _see_other(login_url(exc.next_url))


def register(app: FastAPI) -> None:
    """Mount the console on `app` (its router and the login redirect)."""
    app.add_exception_handler(LoginRequired, _login_redirect)
    app.include_router(router)
