"""`Admission`: at most N requests inside the application at once, the rest queued in arrival order.

Why: under a launch a few hundred requests are in progress on the one event loop, and a
request needs several loop iterations (parse, wait for a database thread, render, send), each
behind the callbacks of every other request in progress. `/healthz` then took over a second to
answer although it costs almost nothing. With a gate in front of the application only N
requests are past it; the others wait on a future (no loop work until admitted), and the paths
the gate lets by (`/healthz`) meet a loop with at most N others on it. A waiting request that is
not admitted within the timeout is answered like a busy database: 503 with `Retry-After`, nothing
of it read or stored.

One timer for the whole queue, not one per waiter: every waiter has the same timeout, so the
deadlines are in queue order and only the oldest's needs a timer.
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Awaitable, Callable

from starlette.types import ASGIApp, Receive, Scope, Send

Refusal = Callable[[Scope], Awaitable[ASGIApp]]


class _Gate:
    """The admission state of one event loop (asyncio futures belong to their loop)."""

    def __init__(self, limit: int, timeout: float) -> None:
        self.free = limit
        self.timeout = timeout
        self.waiting: deque[tuple[float, asyncio.Future[bool]]] = deque()
        self.timer: asyncio.TimerHandle | None = None

    async def enter(self) -> bool:
        """True once admitted (a place is then held until `leave`), False after the timeout."""
        if self.free and not self.waiting:
            self.free -= 1
            return True
        loop = asyncio.get_running_loop()
        admitted: asyncio.Future[bool] = loop.create_future()
        self.waiting.append((loop.time() + self.timeout, admitted))
        if self.timer is None:
            self.timer = loop.call_at(self.waiting[0][0], self._expire)
        try:
            return await admitted
        except asyncio.CancelledError:
            if admitted.done() and not admitted.cancelled() and admitted.result():
                self.leave()  # admitted just as the request was cancelled: pass the place on
            raise

    def leave(self) -> None:
        """Hand the place to the oldest waiter still waiting, else free it."""
        while self.waiting:
            _, admitted = self.waiting.popleft()
            if not admitted.done():
                admitted.set_result(True)
                return
        self.free += 1

    def _expire(self) -> None:
        loop = asyncio.get_running_loop()
        now = loop.time()
        while self.waiting and (self.waiting[0][0] <= now or self.waiting[0][1].done()):
            _, admitted = self.waiting.popleft()
            if not admitted.done():
                admitted.set_result(False)
        self.timer = loop.call_at(self.waiting[0][0], self._expire) if self.waiting else None


class Admission:
    """Pure ASGI middleware: at most `limit` HTTP requests in `app` at once, first come first
    served; a request waiting longer than `timeout` seconds gets `refuse(scope)`'s answer.
    Requests for a path in `bypass` (the health probe) go straight through."""

    def __init__(self, app: ASGIApp, *, limit: int, timeout: float, refuse: Refusal,
                 bypass: frozenset[str] = frozenset({"/healthz"})) -> None:
        self.app = app
        self.limit = limit
        self.timeout = timeout
        self.refuse = refuse
        self.bypass = bypass
        self._gates: dict[int, _Gate] = {}

    def _gate(self) -> _Gate:
        loop = id(asyncio.get_running_loop())
        gate = self._gates.get(loop)
        if gate is None:
            gate = self._gates[loop] = _Gate(self.limit, self.timeout)
        return gate

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["path"] in self.bypass:
            await self.app(scope, receive, send)
            return
        gate = self._gate()
        if not await gate.enter():
            answer = await self.refuse(scope)
            await answer(scope, receive, send)
            return
        try:
            await self.app(scope, receive, send)
        finally:
            gate.leave()
