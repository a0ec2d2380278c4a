"""Every console route, listed from the app's router, as anonymous, participant, researcher and
admin: anonymous visitors and participants are sent to the login page, a researcher reads and
exports but every changing action answers 403, an admin gets every page and every change.

A new route under /admin makes this test fail until it has a case in CASES: nothing is forgotten.
"""

from __future__ import annotations

import io
import re
import zipfile
from pathlib import Path
from typing import Any

import pytest
from admin_support import (
    car_database,
    create_account,
    form_token,
    logged_in,
    table1_answers,
    take_part,
)
from fastapi.routing import APIRoute
from fastapi.testclient import TestClient
from webtest_support import Walker

from app.config import Settings
from app.db import make_engine, make_session_factory
from app.services import human_models

REPO = Path(__file__).resolve().parents[2]


def _delivery_zip() -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as archive:
        for path in sorted((REPO / "studies" / "delivery").rglob("*")):
            if path.is_file():
                archive.write(path, f"delivery/{path.relative_to(REPO / 'studies' / 'delivery')}")
    return out.getvalue()


# (method, path) -> (changes something, form data or None, files or None, admin's expected status).
CASES: dict[tuple[str, str], tuple[bool, dict[str, str] | None, Any, int]] = {
    ("GET", "/admin"): (False, None, None, 200),
    ("GET", "/admin/studies/{slug}"): (False, None, None, 200),
    ("GET", "/admin/studies/{slug}/live"): (False, None, None, 200),
    ("GET", "/admin/studies/{slug}/human-model"): (False, None, None, 200),
    ("GET", "/admin/studies/{slug}/human-models/{number}"): (False, None, None, 200),
    ("GET", "/admin/studies/{slug}/human-models/{number}/pddl"): (False, None, None, 200),
    ("GET", "/admin/studies/{slug}/export"): (False, None, None, 200),
    ("POST", "/admin/studies/{slug}/open"): (True, {"state": "closed"}, None, 303),
    ("POST", "/admin/studies/{slug}/phase"): (True, {"phase": "test"}, None, 303),
    ("POST", "/admin/studies/{slug}/human-model"): (True, {"reviewed": "REVIEWED"}, None, 303),
    ("POST", "/admin/import"): (True, {}, "ZIP", 200),
    ("POST", "/admin/logout"): (False, {}, None, 303),
    # The loop (app/routes/loop.py). No job, model version or publication exists in this
    # database, so an admin reaching those gets the service's 404 / 422, past the role check.
    ("GET", "/admin/studies/{slug}/loop"): (False, None, None, 200),
    ("GET", "/admin/studies/{slug}/results"): (False, None, None, 200),
    ("GET", "/admin/studies/{slug}/results/{figure}.svg"): (False, None, None, 404),
    ("GET", "/admin/jobs/{job_id}"): (False, None, None, 404),
    ("GET", "/admin/jobs/{job_id}/figures/{figure}.svg"): (False, None, None, 404),
    ("POST", "/admin/jobs/{job_id}/cancel"): (True, {}, None, 404),
    ("POST", "/admin/jobs/{job_id}/rerun"): (True, {}, None, 404),
    ("POST", "/admin/jobs/{job_id}/pick"): (True, {"problem": "p", "choice": "c0"}, None, 404),
    ("POST", "/admin/studies/{slug}/retrain"): (True, {"algorithm": "ridge"}, None, 303),
    ("POST", "/admin/studies/{slug}/models/{number}/approve"): (True, {}, None, 404),
    ("POST", "/admin/studies/{slug}/generate"): (True, {}, None, 422),
    ("POST", "/admin/studies/{slug}/publish"): (True, {}, None, 404),
    ("POST", "/admin/studies/{slug}/pilot"): (True, {"participants": "5", "seed": "2"}, None, 303),
    ("GET", "/admin/jobs/{job_id}/reports/{key}.html"): (False, None, None, 404),
}
# Reachable without a login (the login page itself).
PUBLIC = {("GET", "/admin/login"), ("POST", "/admin/login")}


def admin_routes(app: Any) -> list[tuple[str, str]]:
    """(method, path) of every route under /admin, as the app's router resolves them (FastAPI
    0.16x keeps included routers as one entry that expands into its effective routes)."""
    endpoints: list[tuple[str, set[str]]] = []
    for route in app.routes:
        if hasattr(route, "effective_route_contexts"):
            endpoints += [(c.path, set(c.methods or ())) for c in route.effective_route_contexts()]
        elif isinstance(route, APIRoute):
            endpoints.append((route.path, set(route.methods)))
    return sorted({(method, path) for path, methods in endpoints if path.startswith("/admin")
                   for method in methods - {"HEAD"}})


def _call(client: TestClient, method: str, path: str, case: tuple[bool, Any, Any, int], token: str | None,
          reviewed: str) -> Any:
    url = (path.replace("{slug}", "car").replace("{number}", "1").replace("{job_id}", "1")
           .replace("{figure}", "test_scores").replace("{key}", "n5-s2"))
    if method == "GET":
        return client.get(url)
    _, data, files, _ = case
    form = {k: (reviewed if v == "REVIEWED" else v) for k, v in (data or {}).items()}
    if token is not None:
        form["csrf"] = token
    upload = {"package": ("delivery.zip", _delivery_zip(), "application/zip")} if files == "ZIP" else None
    return client.post(url, data=form, files=upload)


@pytest.fixture
def console(settings: Settings, client: TestClient) -> TestClient:
    """The car study with twenty participants' answers (Table 1) and human-model version 1
    approved from them; two later participants changed the proposal since (q8 now divided)."""
    package = car_database(settings.database_url, answered=True)
    engine = make_engine(settings)
    with make_session_factory(engine)() as session:
        human_models.approve_proposal(session, slug="car", reviewed_sha256=None, approver=None,
                                      approver_name="cli:test")
    engine.dispose()
    for i in range(2):
        take_part(TestClient(client.app, follow_redirects=False), "car", f"late-{i}", table1_answers(package, 0))
    create_account(settings, "admin@example.org", "admin")
    create_account(settings, "researcher@example.org", "researcher")
    return client


def test_every_admin_route_has_a_case(client: TestClient) -> None:
    listed = set(admin_routes(client.app)) - PUBLIC
    assert listed == set(CASES), f"add these routes to CASES: {sorted(listed - set(CASES))}; " \
                                 f"gone: {sorted(set(CASES) - listed)}"


def _ordered(routes: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """Reads first, then changes, logout last (it ends the session)."""
    return sorted(routes, key=lambda r: (r == ("POST", "/admin/logout"), r[0] == "POST", r[1]))


def test_anonymous_and_participants_are_sent_to_the_login_page(console: TestClient) -> None:
    participant = TestClient(console.app, follow_redirects=False)
    Walker(participant, slug="car", pid="just-a-participant").first_plan()
    for who in (TestClient(console.app, follow_redirects=False), participant):
        for method, path in _ordered(admin_routes(console.app)):
            if (method, path) in PUBLIC:
                continue
            response = _call(who, method, path, CASES[(method, path)], None, "0" * 64)
            assert response.status_code == 303, (method, path, response.status_code, response.text[:300])
            assert response.headers["location"].startswith("/admin/login"), (method, path)
    assert console.get("/admin/login").status_code == 200


def test_a_researcher_reads_and_exports_and_every_change_answers_403(console: TestClient) -> None:
    researcher = logged_in(console.app, "researcher@example.org")
    token = form_token(researcher)
    for method, path in _ordered(admin_routes(console.app)):
        if (method, path) in PUBLIC:
            continue
        case = CASES[(method, path)]
        response = _call(researcher, method, path, case, token, "0" * 64)
        changes = case[0]
        expected = 403 if changes else case[3]
        assert response.status_code == expected, (method, path, response.status_code, response.text[:300])
    # Nothing changed: the study is open, in its training phase, with one human-model version.
    admin = logged_in(console.app, "admin@example.org")
    page = admin.get("/admin/studies/car").text
    assert re.search(r'id="phase">train<', page) and re.search(r'id="open-state">open<', page)
    assert "version 2" not in admin.get("/admin/studies/car/human-model").text.split("Approved versions")[1]
    assert "delivery" not in admin.get("/admin").text


def test_an_admin_gets_every_page_and_every_change(console: TestClient) -> None:
    admin = logged_in(console.app, "admin@example.org")
    token = form_token(admin)
    reviewed = re.search(r'name="reviewed" value="([0-9a-f]{64})"',
                         admin.get("/admin/studies/car/human-model").text)
    assert reviewed, "the proposal differs from version 1, so it can be approved"
    for method, path in _ordered(admin_routes(console.app)):
        if (method, path) in PUBLIC:
            continue
        case = CASES[(method, path)]
        response = _call(admin, method, path, case, token, reviewed.group(1))
        assert response.status_code == case[3], (method, path, response.status_code, response.text[:300])
    assert admin.get("/admin").status_code == 303  # logged out by the last route
    again = logged_in(console.app, "admin@example.org")
    page = again.get("/admin/studies/car").text
    assert 'id="phase">test<' in page and 'id="open-state">closed<' in page
    assert again.get("/admin/studies/car/human-models/2").status_code == 200
    assert "delivery" in again.get("/admin").text


def test_a_change_without_the_form_token_is_refused(console: TestClient) -> None:
    admin = logged_in(console.app, "admin@example.org")
    response = admin.post("/admin/studies/car/open", data={"state": "closed"})
    assert response.status_code == 403
    forged = admin.post("/admin/studies/car/open", data={"state": "closed", "csrf": "1.forged"})
    assert forged.status_code == 403
    assert 'id="open-state">open<' in admin.get("/admin/studies/car").text
