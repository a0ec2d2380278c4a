"""`create_app()`: the FastAPI application, its routes, static files and the one error handler.

Errors become HTTP in exactly one place, `handle_error`: the platform's `AppError`s, the
planner's `PlannerError`s (bad study input), request validation failures and unknown routes. A
participant sees a page that says what happened and what to do; htmx gets a small fragment; a
program asking for JSON gets `{"error": ..., "detail": ...}`.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.config import Settings, get_settings, project_root
from app.db import database_reachable, make_engine, make_session_factory
from app.deps import NoSession
from app.errors import AppError
from app.routes import admin, participant
from app.schemas import ErrorBody, Health
from app.templating import is_htmx, render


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


async def handle_error(request: Request, exc: Exception) -> Response:
    if isinstance(exc, NoSession) and request.method == "GET":
        return RedirectResponse(f"/s/{exc.slug}", status_code=303)
    status, title, message = _describe(exc)
    if "application/json" in request.headers.get("accept", ""):
        return JSONResponse(ErrorBody(error=title, detail=message).model_dump(), status_code=status)
    if is_htmx(request):
        return render(request, "error.html", {"title": title, "message": message, "status": status},
                      status_code=status, block="error_message")
    return render(request, "error.html", {"title": title, "message": message, "status": status},
                  status_code=status)


def create_app(settings: Settings | None = None) -> FastAPI:
    """The web application for `settings` (default: from the environment)."""
    settings = settings or get_settings()
    engine = make_engine(settings)
    app = FastAPI(title="Explicable", docs_url=None, redoc_url=None, openapi_url=None)
    app.state.settings = settings
    app.state.engine = engine
    app.state.session_factory = make_session_factory(engine)

    for error_type in (AppError, RequestValidationError, StarletteHTTPException, Exception):
        app.add_exception_handler(error_type, handle_error)
    _register_planner_errors(app)

    @app.get("/healthz")
    def healthz() -> JSONResponse:
        """200 when the database answers, 503 otherwise (for load balancers and `make run`)."""
        if database_reachable(engine):
            return JSONResponse(Health(status="ok", database="reachable").model_dump())
        return JSONResponse(Health(status="unavailable", database="unreachable").model_dump(), status_code=503)

    @app.middleware("http")
    async def security_headers(request: Request, call_next):  # type: ignore[no-untyped-def]
        response: Response = await call_next(request)
        response.headers.setdefault("X-Content-Type-Options", "nosniff")
        response.headers.setdefault("X-Frame-Options", "DENY")
        response.headers.setdefault("Referrer-Policy", "same-origin")
        if request.url.path.startswith("/s/"):
            response.headers.setdefault("Cache-Control", "no-store")
        return response

    app.include_router(participant.router)
    admin.register(app)
    app.mount("/static", StaticFiles(directory=str(project_root() / "static")), name="static")
    return app


def _register_planner_errors(app: FastAPI) -> None:
    from planner.errors import PlannerError

    app.add_exception_handler(PlannerError, handle_error)
