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
