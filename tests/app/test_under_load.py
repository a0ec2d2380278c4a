"""The server under load (issue 8): no blocking database call on the event loop, one connection
per request held only while its queries run, a quick 503 + Retry-After when the database cannot
take a request, and /healthz answering within a second meanwhile.

The requests run on one real event loop (httpx2's ASGI transport), concurrently, as uvicorn runs
them; the database is held locked by another connection to play "saturated"."""

from __future__ import annotations

import asyncio
import re
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import httpx2
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import event, text
from test_invalid_input import snapshot
from webtest_support import OnPlan, Walker, import_into, tiny_study

from app.config import Settings
from app.db import WRITE_OPTION, make_engine
from app.main import create_app


@contextmanager
def database_locked(settings: Settings) -> Iterator[None]:
    """Another client holds the write lock (SQLite) or every plan slot, assignment and study row
    (PostgreSQL: a label's insert waits for its assignment row, a claim for the study's)."""
    engine = make_engine(settings, pool_size=1)
    conn = engine.connect().execution_options(**{WRITE_OPTION: True})
    try:
        if settings.is_sqlite:
            conn.begin()  # BEGIN IMMEDIATE: the write lock, until rollback
            conn.exec_driver_sql("SELECT 1")
        else:
            conn.execute(text("SELECT id FROM plan_slots FOR UPDATE"))
            conn.execute(text("SELECT id FROM assignments FOR UPDATE"))
            conn.execute(text("SELECT id FROM studies FOR UPDATE"))
        yield
    finally:
        conn.rollback()
        conn.close()
        engine.dispose()


def quick(settings: Settings) -> Settings:
    return settings.model_copy(update={"sqlite_busy_timeout_ms": 1000, "db_queue_timeout_seconds": 1.0})


async def _during_lock(app, cookies: dict[str, str], plan_path: str, token: str,  # type: ignore[no-untyped-def]
                       key: str) -> tuple[list[httpx2.Response], list[float]]:
    transport = httpx2.ASGITransport(app=app)
    async with httpx2.AsyncClient(transport=transport, base_url="http://test", cookies=cookies) as c:
        async def write(step: int) -> httpx2.Response:
            return await c.post(f"{plan_path}/shown", data={"csrf": token, "plan": key, "step": str(step)},
                                headers={"Accept": "application/json"})

        async def health() -> float:
            started = time.perf_counter()
            r = await c.get("/healthz")
            assert r.status_code == 200
            return time.perf_counter() - started

        writes = [asyncio.create_task(write(1 + i % 2)) for i in range(6)]
        await asyncio.sleep(0.2)  # the writes are waiting for the lock now
        health_times = [await health() for _ in range(3)]
        return list(await asyncio.gather(*writes)), health_times


def test_saturated_database_gives_a_quick_503_and_healthz_still_answers(on_first_plan: OnPlan,
                                                                       settings: Settings) -> None:
    walker, plan, token, key = on_first_plan
    app = create_app(quick(settings))
    cookies = dict(walker.client.cookies)
    engine = make_engine(settings)
    before = snapshot(engine)
    started = time.perf_counter()
    with database_locked(settings):
        responses, health_times = asyncio.run(_during_lock(app, cookies, plan.url.path, token, key))
    elapsed = time.perf_counter() - started
    # Blocking writes on the event loop would have held /healthz up behind the lock.
    assert max(health_times) < 1.0, health_times
    assert {r.status_code for r in responses} == {503}
    assert all(int(r.headers["retry-after"]) >= 1 for r in responses)
    assert "try again" in responses[0].json()["detail"]
    assert elapsed < 15, "a saturated database must be answered in seconds, not after a 30 s pool timeout"
    assert snapshot(engine) == before
    engine.dispose()
    # Once the lock is gone the same form goes through.
    with TestClient(app, follow_redirects=False, cookies=cookies) as c:
        assert c.post(f"{plan.url.path}/shown", data={"csrf": token, "plan": key, "step": "1"}).status_code == 303


def test_healthz_is_503_quickly_when_the_database_does_not_answer() -> None:
    dead = Settings(environment="test", database_url="postgresql+psycopg://nobody@10.255.255.1:5432/none",
                    secret_key="s" * 40)
    with TestClient(create_app(dead)) as client:
        started = time.perf_counter()
        r = client.get("/healthz")
        assert r.status_code == 503 and r.json()["database"] == "unreachable"
        assert time.perf_counter() - started < 1.5
        page = client.get("/")
        assert page.status_code == 503 and page.headers["retry-after"]


def test_a_request_holds_one_connection_only_while_its_queries_run(settings: Settings) -> None:
    """Many simultaneous page views never need more connections than database threads, and no
    connection is checked out while a page renders (the old per-dependency sessions held one
    across every thread-pool hop and the rendering)."""
    import_into(settings, tiny_study(plans=6, k=20, n=3))
    small = settings.model_copy(update={"db_threads": 2})
    app = create_app(small)
    client = TestClient(app, follow_redirects=False)
    plan = Walker(client, pid="pooler").first_plan()
    checked_out = 0
    peak = 0
    during_render: list[int] = []
    lock = threading.Lock()

    @event.listens_for(app.state.engine, "checkout")
    def _out(*_: object) -> None:
        nonlocal checked_out, peak
        with lock:
            checked_out += 1
            peak = max(peak, checked_out)

    @event.listens_for(app.state.engine, "checkin")
    def _in(*_: object) -> None:
        nonlocal checked_out
        with lock:
            checked_out -= 1

    import app.routes.participant as routes

    original = routes.render

    def spying_render(*args, **kwargs):  # type: ignore[no-untyped-def]
        during_render.append(checked_out)
        return original(*args, **kwargs)

    routes.render = spying_render  # type: ignore[assignment]
    try:
        for _ in range(3):  # one at a time: nothing else can hold a connection meanwhile
            assert client.get(plan.url.path).status_code == 200

        async def many() -> list[int]:
            transport = httpx2.ASGITransport(app=app)
            async with httpx2.AsyncClient(transport=transport, base_url="http://test",
                                         cookies=dict(client.cookies)) as c:
                rs = await asyncio.gather(*(c.get(plan.url.path) for _ in range(40)))
                return [r.status_code for r in rs]

        statuses = asyncio.run(many())
    finally:
        routes.render = original  # type: ignore[assignment]
    assert statuses == [200] * 40
    assert peak <= 2
    assert during_render[:3] == [0, 0, 0], during_render
    assert re.search(r'id="resume-code"', plan.text)


@pytest.mark.parametrize("threads", [1, 3])
def test_pool_is_sized_to_the_database_threads(settings: Settings, threads: int) -> None:
    app = create_app(settings.model_copy(update={"db_threads": threads}))
    pool = app.state.engine.pool
    assert pool.size() == threads and pool._max_overflow == 0  # noqa: SLF001 - what we configured


# --- the one queue: at most `db_threads` requests at the database, the rest wait in order ---------


class HeldLanding:
    """The landing page's database work waits until released; the study link notes its slug: so
    a test sees which requests got into the application, and in which order."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        from app.services import participant_pages as pages

        self.entered: list[str] = []
        self.release = threading.Semaphore(0)
        original = pages.study_link

        def held(_session: object, **_: object) -> list[object]:
            self.entered.append("held")
            assert self.release.acquire(timeout=30)
            return []

        def noted(session: object, *, slug: str, **kwargs: object) -> object:
            self.entered.append(slug)
            return original(session, slug=slug, **kwargs)  # type: ignore[arg-type]

        monkeypatch.setattr(pages, "landing", held)
        monkeypatch.setattr(pages, "study_link", noted)

    @contextmanager
    def freed(self) -> Iterator[None]:
        """Whatever the test asserted, no held request outlives it."""
        try:
            yield
        finally:
            self.release.release(10)

    async def until(self, count: int) -> None:
        for _ in range(1000):
            if len(self.entered) >= count:
                return
            await asyncio.sleep(0.01)
        raise AssertionError(f"only {self.entered} got in")


@pytest.fixture
def sqlite_only(tmp_path) -> Settings:  # type: ignore[no-untyped-def]
    """The queue is the same on either database: one is enough."""
    from webtest_support import sqlite_settings

    from app.migrate import upgrade

    settings = sqlite_settings(tmp_path)
    upgrade(settings)
    return settings


def test_requests_beyond_the_database_threads_wait_their_turn_in_arrival_order_while_healthz_goes_past(
        sqlite_only: Settings, monkeypatch: pytest.MonkeyPatch) -> None:
    app = create_app(sqlite_only.model_copy(update={"db_threads": 2}))
    gate = HeldLanding(monkeypatch)

    async def scenario() -> tuple[list[int], list[int], int]:
        with gate.freed():
            return await steps()

    async def steps() -> tuple[list[int], list[int], int]:
        async with httpx2.AsyncClient(transport=httpx2.ASGITransport(app=app), base_url="http://test") as c:
            held = [asyncio.create_task(c.get("/")) for _ in range(2)]
            await gate.until(2)
            queued = []
            for slug in ("first", "second", "third"):
                queued.append(asyncio.create_task(c.get(f"/s/{slug}")))
                await asyncio.sleep(0.05)  # they arrive in this order
            assert gate.entered == ["held", "held"], "a request got past two in progress"
            health = await c.get("/healthz")
            head = await c.head("/healthz")
            assert gate.entered == ["held", "held"]
            gate.release.release()  # one place frees: the queue goes through it in order
            await gate.until(5)
            gate.release.release()
            return ([r.status_code for r in await asyncio.gather(*held)],
                    [r.status_code for r in await asyncio.gather(*queued)], health.status_code + head.status_code)

    held, queued, health = asyncio.run(scenario())
    assert health == 400  # both /healthz answers 200 while the queue was full
    assert gate.entered == ["held", "held", "first", "second", "third"]
    assert held == [200, 200] and queued == [404, 404, 404]


def test_a_request_without_a_database_thread_in_time_gets_a_503_with_retry_after(
        sqlite_only: Settings, monkeypatch: pytest.MonkeyPatch) -> None:
    app = create_app(sqlite_only.model_copy(update={"db_threads": 1, "db_queue_timeout_seconds": 0.3}))
    gate = HeldLanding(monkeypatch)

    async def scenario() -> tuple[httpx2.Response, httpx2.Response, httpx2.Response]:
        with gate.freed():
            return await steps()

    async def steps() -> tuple[httpx2.Response, httpx2.Response, httpx2.Response]:
        async with httpx2.AsyncClient(transport=httpx2.ASGITransport(app=app), base_url="http://test") as c:
            held = asyncio.create_task(c.get("/"))
            await gate.until(1)
            refused = await c.get("/s/waiting", headers={"Accept": "application/json"})
            gate.release.release()
            after = await c.get("/s/after")
            return await held, refused, after

    held, refused, after = asyncio.run(scenario())
    assert refused.status_code == 503 and int(refused.headers["retry-after"]) >= 1
    assert "try again" in refused.json()["detail"]
    assert refused.headers["x-content-type-options"] == "nosniff"
    assert gate.entered == ["held", "after"], "the refused request never reached the database"
    assert (held.status_code, after.status_code) == (200, 404)
