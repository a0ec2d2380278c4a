"""Console login: the cookie's flags, logout, disabled accounts, and the rate limits on refused
logins per account and per client address (the limit, the lockout, and its end)."""

from __future__ import annotations

from datetime import timedelta

import pytest
from admin_support import PASSWORD, create_account, log_in, logged_in
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.config import Settings
from app.db import make_engine, make_session_factory, run_write
from app.main import create_app
from app.models import AdminSession, LoginFailure, utcnow
from app.services import accounts


def test_login_sets_a_separate_httponly_lax_cookie_and_logout_ends_the_session(settings: Settings,
                                                                               client: TestClient) -> None:
    create_account(settings, "admin@example.org", "admin")
    response = log_in(client, "Admin@Example.org")
    assert response.status_code == 303 and response.headers["location"] == "/admin"
    cookie = next(c for c in response.headers.get_list("set-cookie") if c.startswith("explicable_admin="))
    flags = {part.strip().lower() for part in cookie.split(";")}
    assert {"httponly", "path=/admin", "samesite=lax"} <= flags and "secure" not in flags
    assert client.get("/admin").status_code == 200
    token = client.get("/admin").text.split('name="csrf" value="')[1].split('"')[0]
    assert client.post("/admin/logout", data={"csrf": token}).status_code == 303
    client.cookies.delete("explicable_admin")
    assert client.get("/admin").status_code == 303
    engine = make_engine(settings)
    with Session(engine) as s:
        assert s.scalar(select(func.count()).select_from(AdminSession)) == 0
    engine.dispose()


def test_the_cookie_is_secure_in_production(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from webtest_support import sqlite_settings

    from app.migrate import upgrade

    settings = sqlite_settings(tmp_path).model_copy(update={"environment": "production"})
    upgrade(settings)
    create_account(settings, "admin@example.org", "admin")
    app = create_app(settings)
    # Behind a TLS proxy the app sees plain http: production alone makes the cookies Secure.
    with TestClient(app, follow_redirects=False) as plain:
        nonce = plain.get("/admin/login").headers["set-cookie"]
    assert nonce.startswith("explicable_admin_login=") and "secure" in nonce.lower()
    with TestClient(app, follow_redirects=False, base_url="https://testserver") as client:
        response = log_in(client, "admin@example.org")
    cookie = next(c for c in response.headers.get_list("set-cookie") if c.startswith("explicable_admin="))
    assert "secure" in cookie.lower() and "httponly" in cookie.lower()


def test_a_wrong_password_and_a_disabled_account_are_refused_alike(settings: Settings, client: TestClient) -> None:
    create_account(settings, "r@example.org", "researcher")
    wrong = log_in(client, "r@example.org", "not the password at all")
    unknown = log_in(client, "nobody@example.org")
    assert wrong.status_code == unknown.status_code == 401
    assert "Wrong email or password" in wrong.text and "Wrong email or password" in unknown.text
    assert logged_in(client.app, "r@example.org").get("/admin").status_code == 200
    session_client = logged_in(client.app, "r@example.org")
    engine = make_engine(settings)
    with make_session_factory(engine)() as s:
        run_write(s, lambda s: accounts.disable_user(s, email="r@example.org", now=utcnow()))
    engine.dispose()
    assert session_client.get("/admin").status_code == 303, "disabling ends the sessions at once"
    assert log_in(client, "r@example.org").status_code == 401


def test_the_login_form_needs_its_token(settings: Settings, client: TestClient) -> None:
    create_account(settings, "admin@example.org", "admin")
    response = client.post("/admin/login", data={"email": "admin@example.org", "password": PASSWORD})
    assert response.status_code == 403
    assert "explicable_admin=" not in response.headers.get("set-cookie", "")


def test_refused_logins_lock_the_account_then_the_window_frees_it(settings: Settings) -> None:
    settings = settings.model_copy(update={"login_failures_per_account": 3, "login_window_seconds": 600})
    create_account(settings, "admin@example.org", "admin")
    with TestClient(create_app(settings), follow_redirects=False) as client:
        for _ in range(3):
            assert log_in(client, "admin@example.org", "wrong password here").status_code == 401
        locked = log_in(client, "admin@example.org")  # the right password, during the lockout
        assert locked.status_code == 429 and "Too many refused logins" in locked.text
        assert 1 <= int(locked.headers["retry-after"]) <= 601
        assert "explicable_admin=" not in locked.headers.get("set-cookie", "")
        # Another account from the same address is not locked by this one's failures.
        create_account(settings, "other@example.org", "researcher")
        assert log_in(client, "other@example.org").status_code == 303
        # Once the failures have left the window, the right password works again.
        _age_failures(settings, timedelta(seconds=601))
        assert log_in(client, "admin@example.org").status_code == 303


def test_refused_logins_from_one_address_lock_that_address_for_every_account(settings: Settings) -> None:
    settings = settings.model_copy(update={"login_failures_per_account": 100, "login_failures_per_address": 4})
    create_account(settings, "admin@example.org", "admin")
    with TestClient(create_app(settings), follow_redirects=False) as client:
        for n in range(4):
            assert log_in(client, f"guess-{n}@example.org", "guess guess guess").status_code == 401
        assert log_in(client, "admin@example.org").status_code == 429
    engine = make_engine(settings)
    with Session(engine) as s:
        addresses = set(s.scalars(select(LoginFailure.address)))
    engine.dispose()
    assert addresses == {"testclient"}


@pytest.mark.parametrize("policy_failures", [2])
def test_the_service_counts_only_the_window(settings: Settings, policy_failures: int) -> None:
    """The rule itself, with a clock: failures older than the window do not count."""
    create_account(settings, "admin@example.org", "admin")
    policy = accounts.LoginPolicy(account_failures=policy_failures, address_failures=100,
                                  window=timedelta(minutes=10))
    engine = make_engine(settings)
    start = utcnow()
    with make_session_factory(engine)() as s:
        def attempt(password: str, at: timedelta) -> accounts.LoginOutcome:
            return run_write(s, lambda s: accounts.attempt_login(s, email="admin@example.org", password=password,
                                                                 address="10.0.0.1", now=start + at, policy=policy))
        assert attempt("bad password one", timedelta(0)).token is None
        assert attempt("bad password two", timedelta(minutes=1)).token is None
        assert attempt(PASSWORD, timedelta(minutes=2)).retry_after == 8 * 60 + 1
        assert attempt(PASSWORD, timedelta(minutes=10, seconds=1)).token is not None
    engine.dispose()


def _age_failures(settings: Settings, by: timedelta) -> None:
    engine = make_engine(settings)
    with make_session_factory(engine)() as s:
        def work(s: Session) -> None:
            for failure in s.scalars(select(LoginFailure)):
                failure.at = failure.at - by
        run_write(s, work)
    engine.dispose()
