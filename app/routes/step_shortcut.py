"""`StepShortcut`: a step's "shown" and label POSTs reach their route functions without FastAPI's
router and request handling.

These two are about 85% of a launch's requests, and FastAPI's part of each (matching the
router's routes, the request handler, its exit stack, the exception wrapper) was a fifth of what
the event loop spends on one. They take only the `Request` and read their path themselves
(`app.routes.participant`), so nothing FastAPI would solve is skipped: this middleware, the
innermost, matches exactly their two paths for POST and calls the same functions with the same
`Request`; an `AppError` gets the one error handler's answer, as under FastAPI, and anything else
propagates to Starlette's server-error middleware, as it would from the route. The middlewares
outside (body limit, security headers) apply unchanged; every other request, and any
other method on these paths (405 with `Allow`), goes on to FastAPI.
"""

from __future__ import annotations

import re
from collections.abc import Awaitable, Callable

from starlette.requests import Request
from starlette.responses import Response
from starlette.types import ASGIApp, Receive, Scope, Send

from app.errors import AppError
from app.routes import participant

# Starlette's `{name}` path parameter is `[^/]+`: the same paths the routes match.
_STEP_PATH = re.compile(r"/s/(?P<slug>[^/]+)/plans/(?P<assignment_id>[^/]+)/(?P<kind>shown|labels)")
_HANDLERS: dict[str, Callable[[Request], Awaitable[Response]]] = {
    "shown": participant.step_shown, "labels": participant.save_label}

ErrorHandler = Callable[[Request, Exception], Awaitable[Response]]


class StepShortcut:
    def __init__(self, app: ASGIApp, *, on_error: ErrorHandler) -> None:
        self.app = app
        self.on_error = on_error

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        match = _STEP_PATH.fullmatch(scope["path"]) if scope["type"] == "http" and scope["method"] == "POST" else None
        if match is None:
            await self.app(scope, receive, send)
            return
        scope["path_params"] = {"slug": match["slug"], "assignment_id": match["assignment_id"]}
        request = Request(scope, receive)
        try:
            response = await _HANDLERS[match["kind"]](request)
        except AppError as error:
            response = await self.on_error(request, error)
        await response(scope, receive, send)
