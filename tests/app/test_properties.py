"""Property: whatever a client sends to any route (generated values for every form field, query
parameter and path parameter, repeated fields, any method the route has), the answer is never a
5xx, and an answer of 400-499 leaves the database exactly as it was.

The fields come from a table per route; a test checks the table names every route the app has,
so a new route cannot be forgotten here. Valid values (the page's real form token, the real
plan key, the participant's own assignment id) are mixed in, so that generated requests get
past the form token and reach the checks behind it; a second test attacks each field alone with
the others valid, which sampling rarely does.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from urllib.parse import urlencode

import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given
from hypothesis import settings as hypothesis_settings
from hypothesis import strategies as st
from sqlalchemy import Engine
from starlette.routing import Mount
from test_invalid_input import snapshot
from webtest_support import OnPlan, plan_form

# path -> the fields its forms (POST) or query string (GET/HEAD) carry
FIELDS: dict[str, tuple[str, ...]] = {
    "/": (),
    "/healthz": (),
    "/s/{slug}": ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID"),
    "/s/{slug}/consent": ("csrf", "decision", "PROLIFIC_PID", "STUDY_ID", "SESSION_ID"),
    "/s/{slug}/resume": ("csrf", "code"),
    "/s/{slug}/instructions": (),
    "/s/{slug}/start": ("csrf",),
    "/s/{slug}/plans/{assignment_id}": ("csrf", "plan", "step", "label-1", "label-2", "label-4", "label-99"),
    "/s/{slug}/plans/{assignment_id}/shown": ("csrf", "plan", "step", "label-1", "label-3"),
    "/s/{slug}/plans/{assignment_id}/labels": ("csrf", "plan", "step", "value"),
    "/s/{slug}/questionnaire": ("csrf", "q-q1", "q-q2", "q-q9"),
    "/s/{slug}/done": (),
    "/s/{slug}/full": (),
}

NASTY = st.sampled_from(["", "0", "1", "2", "²", "١", "1.0", "-1", " 1", "\x00", "a\x00b", str(2**31), str(2**63),
                         "9" * 60, "consent", "decline", "yes", "no", "pick", "move", "explicable", "ABCD-EFGH"])
HOSTILE = st.one_of(NASTY, NASTY, st.text(max_size=30),
                    st.integers(min_value=-(2**70), max_value=2**70).map(str))
# Per field: left out, its valid value (most often, so that requests get past the form token),
# a hostile value, or sent twice.
FIELD_CHOICE = st.sampled_from(["absent", "valid", "valid", "valid", "hostile", "hostile", "twice"])


def _routes(client: TestClient) -> dict[str, set[str]]:
    """Every route path of the app with its methods (included routers walked; static files not)."""
    routes: dict[str, set[str]] = {}
    pending = list(client.app.routes)
    while pending:
        route = pending.pop()
        if isinstance(route, Mount):
            continue
        if hasattr(route, "original_router"):  # FastAPI's include_router wrapper
            pending.extend(route.original_router.routes)
            continue
        routes.setdefault(route.path, set()).update(route.methods or ())
    return routes


def test_the_field_table_covers_every_route(client: TestClient) -> None:
    """Every participant route and /healthz (the console's routes have their own role test)."""
    assert {path for path in _routes(client) if not path.startswith("/admin")} == set(FIELDS)


@st.composite
def requests(draw: st.DrawFn, path: str, methods: set[str], known: dict[str, str]) -> tuple[str, str, bytes]:
    method = draw(st.sampled_from(sorted(methods)))
    slug = draw(st.sampled_from(["tiny", "tiny", "tiny"]) | HOSTILE)
    assignment = draw(st.sampled_from([known["assignment_id"]] * 3) | HOSTILE)
    url = path.replace("{slug}", _segment(slug)).replace("{assignment_id}", _segment(assignment))
    pairs: list[tuple[str, str]] = []
    for name in FIELDS[path]:
        choice = draw(FIELD_CHOICE)
        valid = known.get(name)
        if choice == "valid" and valid is not None:
            pairs.append((name, valid))
        elif choice in ("hostile", "valid"):
            pairs.append((name, draw(HOSTILE)))
        elif choice == "twice":
            pairs += [(name, valid or draw(HOSTILE)), (name, draw(HOSTILE))]
    pairs = draw(st.permutations(pairs))
    body = urlencode(pairs).encode()
    if method in ("GET", "HEAD"):
        return method, url + ("?" + body.decode() if body else ""), b""
    return method, url, body


def _segment(value: str) -> str:
    from urllib.parse import quote

    return quote(value, safe="") or "x"


@pytest.mark.parametrize("path", sorted(FIELDS))
def test_no_5xx_and_no_change_on_4xx(on_first_plan: OnPlan, client: TestClient, engine: Engine, path: str) -> None:
    _, plan, token, key = on_first_plan
    known = {"csrf": token, "plan": key, "assignment_id": plan.url.path.rsplit("/", 1)[1], "step": "1",
             "value": "1", "decision": "consent", "q-q1": "yes", "q-q2": "pick", "label-1": "1"}
    methods = _routes(client)[path]

    @hypothesis_settings(max_examples=25, deadline=None, database=None,
                         suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(requests(path, methods, known))
    def check(request: tuple[str, str, bytes]) -> None:
        method, url, body = request
        before = snapshot(engine)
        headers = {"Content-Type": "application/x-www-form-urlencoded"} if body else {}
        response = client.request(method, url, content=body or None, headers=headers)
        assert response.status_code < 500, (method, url, body[:200], response.text[:300])
        if 400 <= response.status_code < 500:
            assert snapshot(engine) == before, (method, url, body[:200], response.status_code)

    check()
    assert re.search(r"/plans/\d+$", plan.url.path) and plan_form(plan.text)


# One value of each kind that has given 500s or been misread ("²" and "١" pass int()).
BAD = ("", "²", "١", "1.0", "-1", " 1", "a\x00b", str(2**31), str(2**63), "9" * 60, "consent", "ABCD-EFGH")


def attacks(path: str, methods: set[str], known: dict[str, str]) -> list[tuple[str, str, bytes]]:
    """Every (method, url, body) with one path parameter or field bad (each of BAD, sent twice,
    left out) and the others valid. Sampled requests rarely get every other field right, so the
    checks behind the form token and the assignment id are reached here one by one."""
    params = [name for name in ("slug", "assignment_id") if "{" + name + "}" in path]
    valid_path = {"slug": "tiny", "assignment_id": known["assignment_id"]}
    valid = {name: known.get(name, "x") for name in FIELDS[path]}
    out = []
    for method in sorted(methods):
        for name in params + list(FIELDS[path]):
            for bad in (*BAD, "twice", "absent"):
                if name in params and bad in ("twice", "absent"):
                    continue
                url = path
                for param in params:
                    url = url.replace("{" + param + "}", _segment(bad if param == name else valid_path[param]))
                pairs = [(field, value) for field, value in valid.items() if field != name]
                if name in valid and bad == "twice":
                    pairs += [(name, valid[name]), (name, "1")]
                elif name in valid and bad != "absent":
                    pairs.append((name, bad))
                body = urlencode(pairs).encode()
                if method in ("GET", "HEAD"):
                    out.append((method, url + ("?" + body.decode() if body else ""), b""))
                else:
                    out.append((method, url, body))
    return out


def test_each_field_alone_under_attack(on_first_plan: OnPlan, client: TestClient, engine: Engine) -> None:
    """No 5xx, and no change on a 4xx, with one field bad at a time (all routes, both databases)."""
    _, plan, token, key = on_first_plan
    known = {"csrf": token, "plan": key, "assignment_id": plan.url.path.rsplit("/", 1)[1], "step": "1",
             "value": "1", "decision": "consent", "q-q1": "yes", "q-q2": "pick", "label-1": "1"}
    routes = _routes(client)
    send_attacks(client, (a for path in sorted(FIELDS) for a in attacks(path, routes[path], known)),
                 lambda: snapshot(engine))


def send_attacks(client: TestClient, requests: Iterable[tuple[str, str, bytes]],
                 state: Callable[[], object]) -> None:
    """Send each (method, url, body): never a 5xx, and `state()` unchanged by every 4xx."""
    before = state()
    for method, url, body in requests:
        headers = {"Content-Type": "application/x-www-form-urlencoded"} if body else {}
        response = client.request(method, url, content=body or None, headers=headers)
        assert response.status_code < 500, (method, url, body[:200], response.text[:300])
        if 400 <= response.status_code < 500:
            assert state() == before, (method, url, body[:200], response.status_code)
        else:
            before = state()
