"""`create_app()`: the FastAPI application, its routes, static files and the one error handler.

Errors become HTTP in exactly one place, `handle_error`: the platform's `AppError`s, the
planner's `PlannerError`s (bad study input), request validation failures and unknown routes. A
participant sees a page that says what happened and what to do; htmx gets a small fragment; a
program asking for JSON gets `{"error": ..., "detail": ...}`. A busy database is a 503 with
`Retry-After`, a 405 names the allowed methods in `Allow`.

Two small ASGI middlewares wrap everything: `BodyLimit` (413 beyond `max_body_bytes`, counted
as the body arrives, so a 200 MB form is never read into memory) and `SecurityHeaders` (CSP,
HSTS in production, no-store on participant pages); inside them `StepShortcut` hands a step's "shown" and label POSTs to their route functions
without FastAPI's router.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.config import Settings, get_settings, project_root
from app.db import Database
from app.deps import Limits
from app.errors import AppError, DatabaseBusy, NoSession, PayloadTooLarge, TooManyRequests
from app.routes import admin, loop, participant
from app.routes.step_shortcut import StepShortcut
from app.schemas import ErrorBody, Health
from app.templating import file_version, is_htmx, render

# Only the site's own scripts and styles; no inline script, no eval, no framing.
CONTENT_SECURITY_POLICY = ("default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
                           "font-src 'self'; connect-src 'self'; form-action 'self'; frame-ancestors 'none'; "
                           "base-uri 'none'")
HSTS = "max-age=31536000; includeSubDomains"
IMMUTABLE = "public, max-age=31536000, immutable"


def _describe(exc: Exception) -> tuple[int, str, str]:
    """(status, title, message) for any error a request can end in."""
    from planner.errors import PlannerError

    if isinstance(exc, AppError):
        return exc.status_code, exc.title, exc.message
    if isinstance(exc, PlannerError):
        return 422, "Study input not accepted", str(exc)
    if isinstance(exc, RequestValidationError):
        problems = []
        for error in exc.errors():
            where = ".".join(str(part) for part in error.get("loc", ())[1:]) or "request"
            problems.append(f"{where}: {error.get('msg', 'invalid')}")
        return 422, "Please check your answers", "; ".join(problems) or "The request was not understood."
    if isinstance(exc, StarletteHTTPException):
        title = {404: "Not found", 405: "Method not allowed"}.get(exc.status_code, "Request not accepted")
        detail = exc.detail if isinstance(exc.detail, str) else title
        if exc.status_code == 404:
            detail = "There is no page at this address. Check the link you were given."
        return exc.status_code, title, detail
    return 500, "Something went wrong", "The server could not complete this request; nothing was changed."


def _headers(exc: Exception) -> dict[str, str]:
    if isinstance(exc, StarletteHTTPException) and exc.headers:
        return dict(exc.headers)  # e.g. Allow on a 405
    if isinstance(exc, DatabaseBusy):
        return {"Retry-After": str(exc.retry_after)}
    if isinstance(exc, TooManyRequests):
        return {"Retry-After": str(exc.retry_after)}
    return {}


async def handle_error(request: Request, exc: Exception) -> Response:
    if isinstance(exc, NoSession) and request.method in ("GET", "HEAD"):
        return RedirectResponse(f"/s/{exc.slug}", status_code=303)
    status, title, message = _describe(exc)
    headers = _headers(exc)
    if "application/json" in request.headers.get("accept", ""):
        return JSONResponse(ErrorBody(error=title, detail=message).model_dump(), status_code=status, headers=headers)
    context = {"title": title, "message": message, "status": status}
    response = render(request, "error.html", context, status_code=status,
                      block="error_message" if is_htmx(request) else None)
    response.headers.update(headers)
    return response


class BodyLimit:
    """Refuse a request body over `limit` bytes with 413: at once when Content-Length says so,
    else as soon as the streamed body passes the limit (nothing beyond it is buffered)."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope.get("headers") or ()).get(b"content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > self.limit):
            await self._refuse(scope, receive, send)
            return
        seen = 0

        async def limited_receive() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.limit:
                    raise PayloadTooLarge(self._message())
            return message

        await self.app(scope, limited_receive, send)

    def _message(self) -> str:
        return f"This request is larger than the {self.limit:,} bytes a form may have; nothing was stored."

    async def _refuse(self, scope: Scope, receive: Receive, send: Send) -> None:
        body = JSONResponse(ErrorBody(error="Request too large", detail=self._message()).model_dump(), status_code=413,
                            headers={"Connection": "close"})
        await body(scope, receive, send)


class SecurityHeaders:
    """Headers every answer carries; HSTS only in production (it pins the site to HTTPS)."""

    def __init__(self, app: ASGIApp, *, production: bool) -> None:
        self.app = app
        self.production = production

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path: str = scope.get("path", "")

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers") or [])
                present = {name.lower() for name, _ in headers}
                extra = {
                    b"x-content-type-options": b"nosniff", b"x-frame-options": b"DENY",
                    b"referrer-policy": b"same-origin", b"content-security-policy": CONTENT_SECURITY_POLICY.encode(),
                }
                if self.production:
                    extra[b"strict-transport-security"] = HSTS.encode()
                if path.startswith("/s/"):
                    extra[b"cache-control"] = b"no-store"
                headers += [(name, value) for name, value in extra.items() if name not in present]
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, send_with_headers)


class VersionedStatic(StaticFiles):
    """Static files; `?v=<content hash>` URLs (what `static()` in templates writes) are cached for
    a year, since their content never changes under that URL; others are revalidated."""

    async def get_response(self, path: str, scope: Scope) -> Response:
        response = await super().get_response(path, scope)
        query = dict(pair.split("=", 1) for pair in scope.get("query_string", b"").decode("latin-1").split("&")
                     if "=" in pair)
        fresh = response.status_code == 200 and query.get("v") == file_version(path)
        response.headers["Cache-Control"] = IMMUTABLE if fresh else "no-cache"
        return response


def create_app(settings: Settings | None = None) -> FastAPI:
    """The web application for `settings` (default: from the environment)."""
    settings = settings or get_settings()
    db = Database(settings)

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        yield
        db.dispose()

    # No OpenTelemetry here: without this FastAPI looks up the tracer, meter and logger providers
    # (environment variables) on every request, a few percent of a label's CPU.
    app = FastAPI(title="Explicable", docs_url=None, redoc_url=None, openapi_url=None, lifespan=lifespan,
                  telemetry={"tracing": False, "metrics": False, "logs": False, "operation_spans": False})
    app.state.settings = settings
    app.state.db = db
    app.state.engine = db.engine
    app.state.session_factory = db.sessions
    app.state.limits = Limits.of(settings)

    for error_type in (AppError, RequestValidationError, StarletteHTTPException, Exception):
        app.add_exception_handler(error_type, handle_error)
    _register_planner_errors(app)

    @app.api_route("/healthz", methods=["GET", "HEAD"])
    async def healthz() -> JSONResponse:
        """200 when the database answers within `health_timeout_seconds`, 503 otherwise. Its own
        small pool and threads: it answers even while every request thread is busy."""
        if await db.healthy():
            return JSONResponse(Health(status="ok", database="reachable").model_dump())
        return JSONResponse(Health(status="unavailable", database="unreachable").model_dump(), status_code=503,
                            headers={"Retry-After": "5"})

    app.include_router(participant.router)
    admin.register(app)
    loop.register(app)
    app.mount("/static", VersionedStatic(directory=str(project_root() / "static")), name="static")
    app.add_middleware(StepShortcut, on_error=handle_error)
    app.add_middleware(SecurityHeaders, production=settings.is_production)
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    return app


def _register_planner_errors(app: FastAPI) -> None:
    from planner.errors import PlannerError

    app.add_exception_handler(PlannerError, handle_error)


def factory() -> FastAPI:
    """The app from the environment, for `uvicorn --factory app.main:factory` (several workers)."""
    return create_app()

