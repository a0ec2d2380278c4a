"""Helpers of the console tests: accounts, a logged-in client, and participants who answer the
questionnaire as the paper's Table 1 counts (the car study's `reference_tally`)."""

from __future__ import annotations

import re
import shutil
import sqlite3
import tempfile
from functools import lru_cache
from pathlib import Path
from typing import Any

from argon2 import PasswordHasher
from fastapi.testclient import TestClient
from webtest_support import Walker, csrf_of

from app.config import Settings
from app.db import make_engine, make_session_factory, run_write
from app.models import utcnow
from app.services import accounts
from app.services.importer import import_package, load_package

REPO = Path(__file__).resolve().parents[2]
CAR = REPO / "studies" / "car"
PASSWORD = "a long enough password"

# Cheap argon2 parameters in tests (the real ones cost a large share of a second per hash on a busy
# machine); what is tested is the login logic, not argon2.
accounts.PASSWORD_HASHER = PasswordHasher(time_cost=1, memory_cost=1024, parallelism=1)


def create_account(settings: Settings, email: str, role: str, password: str = PASSWORD) -> None:
    engine = make_engine(settings)
    try:
        with make_session_factory(engine)() as session:
            run_write(session, lambda s: accounts.create_user(s, email=email, password=password, role=role,
                                                              now=utcnow()))
    finally:
        engine.dispose()


def log_in(client: TestClient, email: str, password: str = PASSWORD) -> Any:
    page = client.get("/admin/login")
    return client.post("/admin/login", data={"csrf": csrf_of(page.text), "email": email, "password": password,
                                             "next": "/admin"})


def logged_in(app: Any, email: str) -> TestClient:
    client = TestClient(app, follow_redirects=False)
    response = log_in(client, email)
    assert response.status_code == 303, response.text
    return client


def form_token(client: TestClient) -> str:
    return csrf_of(client.get("/admin").text)


def car_package(tmp_path: Path, *, plans_per_participant: int = 8) -> Any:
    """The car study, with fewer plans per participant when a test needs many quick participants
    (its folder copied to tmp_path/car, for a test to edit further)."""
    if plans_per_participant == 8:
        return load_package(CAR)
    copy = tmp_path / "car"
    shutil.copytree(_car_folder(plans_per_participant), copy)
    return _car_loaded(plans_per_participant)


@lru_cache(maxsize=4)
def _car_folder(plans_per_participant: int) -> Path:
    copy = Path(tempfile.mkdtemp(prefix="car-study-")) / "car"
    shutil.copytree(CAR, copy)
    toml = copy / "study.toml"
    toml.write_text(re.sub(r"plans_per_participant = \d+", f"plans_per_participant = {plans_per_participant}",
                           toml.read_text()))
    return copy


@lru_cache(maxsize=4)
def _car_loaded(plans_per_participant: int) -> Any:
    """Loading (and validating) the package takes seconds: once per test session."""
    return load_package(_car_folder(plans_per_participant))


@lru_cache(maxsize=2)
def _template(answered: bool) -> Path:
    """A SQLite database holding the car study (one plan per participant), and with `answered`
    twenty participants who labelled their plan and answered as Table 1: built once per session."""
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.migrate import upgrade

    folder = Path(tempfile.mkdtemp(prefix="console-template-"))
    # Twenty participants from one TestClient address: the per-address limit is off.
    settings = Settings(environment="test", database_url=f"sqlite:///{folder / 'template.db'}",
                        secret_key="test-secret-" + "x" * 40, new_participants_per_address=0)
    upgrade(settings)
    package = _car_loaded(1)
    import_car(settings, package)
    if answered:
        app = create_app(settings)
        for i in range(20):
            page = take_part(TestClient(app, follow_redirects=False), "car", f"PID{i:02d}", table1_answers(package, i))
            assert page.url.path == "/s/car/done"
        app.state.engine.dispose()
    return folder / "template.db"


@lru_cache(maxsize=2)
def _template_rows(answered: bool) -> tuple[tuple[Any, list[dict[str, Any]]], ...]:
    """Every table's rows of the template, parents before children, as SQLAlchemy reads them
    (so each database gets them in its own types): read once per session."""
    from sqlalchemy import create_engine

    from app.models import Base

    engine = create_engine(f"sqlite:///{_template(answered)}")
    try:
        with engine.connect() as conn:
            return tuple((table, [dict(row._mapping) for row in conn.execute(table.select())])
                         for table in Base.metadata.sorted_tables)
    finally:
        engine.dispose()


def car_database(database_url: str, *, answered: bool) -> Any:
    """Fill the (migrated, empty) database at `database_url` with a copy of the template above;
    the car package (one plan per participant) it holds. SQLite gets the file copied; any other
    database the template's rows (inserted in one transaction, then its id sequences moved past
    them, so the test's own inserts get fresh ids)."""
    if database_url.startswith("sqlite:///"):
        target = database_url.removeprefix("sqlite:///")
        with sqlite3.connect(_template(answered)) as source, sqlite3.connect(target) as destination:
            source.backup(destination)
        return _car_loaded(1)
    from sqlalchemy import create_engine, text

    engine = create_engine(database_url)
    try:
        with engine.begin() as conn:
            for table, rows in _template_rows(answered):
                if rows:
                    conn.execute(table.insert(), rows)
                    if "id" in table.c:
                        conn.execute(text(f"SELECT setval(pg_get_serial_sequence('{table.name}', 'id'), "
                                          f"(SELECT max(id) FROM {table.name}))"))
    finally:
        engine.dispose()
    return _car_loaded(1)


def import_car(settings: Settings, package: Any) -> None:
    engine = make_engine(settings)
    try:
        with make_session_factory(engine)() as session:
            run_write(session, lambda s: import_package(s, package))
    finally:
        engine.dispose()


def table1_answers(package: Any, index: int) -> dict[str, str]:
    """The answers of participant `index` (0-19) such that 20 participants give exactly the
    reference tally of every question (Table 1: 16/4, 20/0, 9/11, 18/2, 15/5, 17/3, 9/11, 5/15)."""
    answers = {}
    for q in package.questionnaire:
        votes = [o.value for o in q.options for _ in range(package.reference_tally[q.id].get(o.value, 0))]
        assert len(votes) == 20, (q.id, votes)
        answers[q.id] = votes[index]
    return answers


def take_part(client: Any, slug: str, pid: str, answers: dict[str, str], label: int = 1) -> Any:
    """One participant over plain form posts: consent, label every action `label`, answer `answers`."""
    walker = Walker(client, slug=slug, pid=pid)
    page = walker.first_plan()
    while "/plans/" in str(page.url):
        page = walker.follow(walker.label_and_submit(page, value=label))
    assert str(page.url).endswith("/questionnaire"), page.url
    data = {"csrf": csrf_of(page.text)} | {f"q-{qid}": value for qid, value in answers.items()}
    return walker.follow(client.post(f"/s/{slug}/questionnaire", data=data))
