"""Hostile and odd input gets a clear 4xx and changes nothing; the answers carry the headers a
deployed site needs (CSP, HSTS and Secure cookies in production, Allow, cache lifetimes).

Each test here names the defect it pins (issue 8, "Hostile input"); all of them failed on the
code before the fix (500s, silent acceptance, missing headers)."""

from __future__ import annotations

import re

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Engine
from test_invalid_input import snapshot
from webtest_support import OnPlan, Walker, csrf_of, import_into, tiny_study

from app.config import Settings
from app.main import create_app
from app.templating import static_url


@pytest.fixture
def on_plan(on_first_plan: OnPlan, client: TestClient) -> OnPlan:
    _, plan, token, key = on_first_plan
    assert client.post(f"{plan.url.path}/shown", data={"csrf": token, "plan": key, "step": 1}).status_code == 303
    return on_first_plan


@pytest.mark.parametrize("step", ["²", "١", "1.0", " 1", "1_0", "+1", "0x1", "", "1" * 60])
def test_step_must_be_ascii_digits(on_plan: OnPlan, client: TestClient, engine: Engine, step: str) -> None:
    _, plan, token, key = on_plan
    before = snapshot(engine)
    for path in ("/shown", "/labels"):
        r = client.post(f"{plan.url.path}{path}", data={"csrf": token, "plan": key, "step": step, "value": "1"})
        assert r.status_code == 422, (path, step, r.status_code)
    r = client.get(plan.url.path, params={"step": step})
    assert r.status_code == (200 if step == "" else 422)
    assert snapshot(engine) == before


@pytest.mark.parametrize("assignment_id", [str(2**31), str(2**63), str(2**64 + 1), "9" * 30, "٣", "-1", "0"])
def test_huge_or_odd_assignment_ids(on_plan: OnPlan, client: TestClient, engine: Engine, assignment_id: str) -> None:
    _, _, token, key = on_plan
    before = snapshot(engine)
    page = client.get(f"/s/tiny/plans/{assignment_id}")
    post = client.post(f"/s/tiny/plans/{assignment_id}/labels",
                       data={"csrf": token, "plan": key, "step": "1", "value": "1"})
    expected = 422 if not assignment_id.isascii() or not assignment_id.isdigit() else 404
    assert (page.status_code, post.status_code) == (expected, expected)
    assert snapshot(engine) == before


def test_nul_bytes_in_slug_cookie_and_fields(on_plan: OnPlan, client: TestClient, engine: Engine) -> None:
    _, plan, token, key = on_plan
    before = snapshot(engine)
    assert client.get("/s/ti%00ny").status_code == 404
    assert client.get("/s/tiny%00/instructions").status_code in (303, 404)
    assert client.post(f"{plan.url.path}/labels", data={"csrf": token, "plan": key + "\x00", "step": "1",
                                                        "value": "1"}).status_code == 422
    assert client.get("/s/tiny", params={"PROLIFIC_PID": "a\x00b"}).status_code == 422
    stranger = TestClient(client.app, follow_redirects=False)
    stranger.cookies.set("explicable_p_tiny", "abc\x00def", path="/s/tiny")
    assert stranger.get(plan.url.path).status_code == 303  # no session: back to the study link
    assert snapshot(engine) == before


@pytest.mark.parametrize("where", ["submit", "labels", "shown", "consent", "questionnaire", "query"])
def test_duplicate_fields_are_refused(on_plan: OnPlan, client: TestClient, engine: Engine, where: str) -> None:
    _, plan, token, key = on_plan
    base = [("csrf", token), ("plan", key)]
    before = snapshot(engine)
    if where == "submit":
        r = client.post(plan.url.path, content=_encode(base + [("label-1", "0"), ("label-1", "1")]), headers=_FORM)
    elif where == "labels":
        r = client.post(f"{plan.url.path}/labels", content=_encode(base + [("step", "1"), ("step", "1"),
                                                                           ("value", "1")]), headers=_FORM)
    elif where == "shown":
        r = client.post(f"{plan.url.path}/shown", content=_encode(base + [("step", "1"), ("step", "2")]),
                        headers=_FORM)
    elif where == "consent":
        r = client.post("/s/tiny/consent", content=_encode([("csrf", token), ("decision", "consent"),
                                                            ("decision", "decline")]), headers=_FORM)
    elif where == "questionnaire":
        r = client.post("/s/tiny/questionnaire", content=_encode([("csrf", token), ("q-q1", "yes"),
                                                                  ("q-q1", "no"), ("q-q2", "pick")]), headers=_FORM)
    else:
        r = client.get("/s/tiny?PROLIFIC_PID=a&PROLIFIC_PID=b")
    assert r.status_code == 422 and "sent twice" in r.text, (where, r.status_code, r.text[:300])
    assert snapshot(engine) == before


_FORM = {"Content-Type": "application/x-www-form-urlencoded"}


def _encode(pairs: list[tuple[str, str]]) -> bytes:
    from urllib.parse import urlencode

    return urlencode(pairs).encode()


def test_body_over_the_limit_is_413(on_plan: OnPlan, client: TestClient, engine: Engine) -> None:
    _, plan, token, key = on_plan
    before = snapshot(engine)
    big = b"csrf=" + token.encode() + b"&plan=" + key.encode() + b"&step=1&value=1&pad=" + b"x" * 1_100_000
    r = client.post(f"{plan.url.path}/labels", content=big, headers=_FORM)
    assert r.status_code == 413
    # Without Content-Length (chunked): refused as the body passes the limit.
    r = client.post(f"{plan.url.path}/labels", content=iter([big[:600_000], big[600_000:]]), headers=_FORM)
    assert r.status_code == 413
    assert snapshot(engine) == before
    small = client.post(f"{plan.url.path}/labels", data={"csrf": token, "plan": key, "step": "1", "value": "1"},
                        headers={"Accept": "application/json"})
    assert small.status_code == 200


def test_production_cookies_are_secure_and_hsts_is_sent(settings: Settings) -> None:
    import_into(settings, tiny_study())
    production = settings.model_copy(update={"environment": "production"})
    with TestClient(create_app(production), base_url="http://behind-a-tls-proxy", follow_redirects=False) as c:
        page = c.get("/s/tiny", params={"PROLIFIC_PID": "secure1"})
        assert "secure" in page.headers["set-cookie"].lower()
        assert page.headers["strict-transport-security"].startswith("max-age=")
        # The proxy's client spoke HTTPS, so the browser sends the Secure cookie back.
        c.cookies.set("explicable_visitor", page.cookies["explicable_visitor"])
        r = c.post("/s/tiny/consent", data={"csrf": csrf_of(page.text), "decision": "consent",
                                            "PROLIFIC_PID": "secure1"})
        assert r.status_code == 303
        assert all("secure" in v.lower() for v in r.headers.get_list("set-cookie"))
    with TestClient(create_app(settings), follow_redirects=False) as c:
        assert "strict-transport-security" not in c.get("/s/tiny").headers


def test_pages_satisfy_a_strict_content_security_policy(settings: Settings, client: TestClient) -> None:
    import_into(settings, tiny_study())
    walker = Walker(client, pid="csp")
    pages = [client.get("/"), walker.open_link()]
    plan = walker.first_plan()
    pages += [plan, client.get("/s/tiny/nope")]
    for page in pages:
        csp = page.headers["content-security-policy"]
        assert "script-src 'self'" in csp and "style-src 'self'" in csp and "unsafe-inline" not in csp
        html = page.text
        inline_scripts = [m for m in re.findall(r"<script(?![^>]*\bsrc=)([^>]*)>", html)
                          if 'type="application/json"' not in m]
        assert not inline_scripts, (page.url, inline_scripts)
        assert " style=" not in html and "javascript:" not in html and "<style" not in html, page.url


def test_405_names_the_allowed_methods(settings: Settings, client: TestClient) -> None:
    import_into(settings, tiny_study())
    r = client.delete("/s/tiny")
    assert r.status_code == 405 and set(r.headers["allow"].replace(" ", "").split(",")) == {"GET", "HEAD"}
    r = client.get("/s/tiny/consent")
    assert r.status_code == 405 and r.headers["allow"] == "POST"


def test_head_works_on_every_page(settings: Settings, client: TestClient) -> None:
    import_into(settings, tiny_study())
    walker = Walker(client, pid="header")
    plan = walker.first_plan()
    for path in ("/", "/healthz", "/s/tiny", "/s/tiny/resume", plan.url.path, "/s/tiny/done", "/s/tiny/questionnaire",
                 "/s/tiny/instructions", "/s/tiny/full", static_url("css/app.css")):
        get, head = client.get(path), client.head(path)
        assert head.status_code == get.status_code, path
        assert head.content == b"", path


def test_hashed_static_urls_are_cached_long(client: TestClient) -> None:
    hashed = client.get(static_url("js/plan.js"))
    assert hashed.status_code == 200 and "immutable" in hashed.headers["cache-control"]
    assert "max-age=31536000" in hashed.headers["cache-control"]
    plain = client.get("/static/js/plan.js")
    assert plain.headers["cache-control"] == "no-cache"
    stale = client.get("/static/js/plan.js?v=0123456789")
    assert stale.headers["cache-control"] == "no-cache"
