"""Every console route under hostile input: for each path parameter and each field of each
route in turn, every kind of bad value (empty, a non-ASCII digit, a decimal, a negative, a NUL
byte, a number past 64 bits, a word, the field sent twice, the field left out) with all the
others valid, from a logged-in admin. The answer is never a 5xx, and an answer of 400-499
leaves the console's data exactly as it was.

The participant routes have the generated-input property in test_properties.py. Here the attack
is exhaustive rather than sampled, one field at a time: a sampled request rarely gets every
other field right, so a check behind the form token, the slug and the job id is rarely reached.
A test checks that the table names every console route, so a new route cannot be forgotten.
Login failures and the admin's own session are left out of the comparison: counting a wrong
password is what the login is for.
"""

from __future__ import annotations

from collections.abc import Iterator
from urllib.parse import quote, urlencode

import pytest
from admin_support import car_database, create_account, form_token, logged_in
from db_state import table_contents
from fastapi.testclient import TestClient
from sqlalchemy import Engine
from test_admin_roles import admin_routes
from test_properties import send_attacks

from app.config import Settings
from app.models import (
    Assignment,
    HumanModelVersion,
    Job,
    JobTask,
    Label,
    ModelVersion,
    Participant,
    Plan,
    PlanSlot,
    Publication,
    Study,
    StudyVersion,
    User,
)

# (method, path) -> the fields its form (POST) or query string (GET) carries.
FIELDS: dict[tuple[str, str], tuple[str, ...]] = {
    ("GET", "/admin"): (),
    ("GET", "/admin/login"): ("next",),
    ("POST", "/admin/login"): ("csrf", "email", "password", "next"),
    ("POST", "/admin/import"): ("csrf", "package"),
    ("GET", "/admin/studies/{slug}"): (),
    ("GET", "/admin/studies/{slug}/live"): (),
    ("POST", "/admin/studies/{slug}/open"): ("csrf", "state"),
    ("POST", "/admin/studies/{slug}/phase"): ("csrf", "phase"),
    ("GET", "/admin/studies/{slug}/human-model"): (),
    ("POST", "/admin/studies/{slug}/human-model"): ("csrf", "reviewed"),
    ("GET", "/admin/studies/{slug}/human-models/{number}"): (),
    ("GET", "/admin/studies/{slug}/human-models/{number}/pddl"): (),
    ("GET", "/admin/studies/{slug}/export"): ("phase", "version", "prolific_ids"),
    ("GET", "/admin/studies/{slug}/loop"): (),
    ("POST", "/admin/studies/{slug}/retrain"): ("csrf", "algorithm", "phase", "human_version"),
    ("POST", "/admin/studies/{slug}/models/{number}/approve"): ("csrf",),
    ("POST", "/admin/studies/{slug}/generate"): ("csrf", "margin", "max_cost", "tolerance", "time_limit"),
    ("POST", "/admin/studies/{slug}/publish"): ("csrf", "job", "switch_phase"),
    ("POST", "/admin/studies/{slug}/pilot"): ("csrf", "participants", "test_participants", "noise", "seed",
                                              "search_seconds", "seeds", "sweep", "algorithm"),
    ("GET", "/admin/studies/{slug}/results"): (),
    ("GET", "/admin/studies/{slug}/results/{figure}.svg"): (),
    ("GET", "/admin/jobs/{job_id}"): (),
    ("GET", "/admin/jobs/{job_id}/figures/{figure}.svg"): (),
    ("GET", "/admin/jobs/{job_id}/reports/{key}.html"): (),
    ("POST", "/admin/jobs/{job_id}/cancel"): ("csrf",),
    ("POST", "/admin/jobs/{job_id}/rerun"): ("csrf",),
    ("POST", "/admin/jobs/{job_id}/pick"): ("csrf", "problem", "choice"),
}
# Logging out ends the session the generated requests need; test_admin_roles.py covers it.
LEFT_OUT = {("POST", "/admin/logout")}
VALID = {"state": "open", "phase": "train", "algorithm": "ridge", "human_version": "latest", "margin": "2",
         "tolerance": "0.01", "time_limit": "5", "job": "1", "switch_phase": "yes", "participants": "5",
         "test_participants": "2", "noise": "0.1", "seed": "1", "search_seconds": "2", "seeds": "1",
         "sweep": "3,4", "problem": "lane-change-left-2", "choice": "c0", "version": "1", "prolific_ids": "true",
         "next": "/admin/studies/car", "email": "admin@example.org"}
PATHS = {"slug": "car", "number": "1", "job_id": "1", "figure": "test_scores", "key": "n5-s0"}
# One value of each kind that has given 500s or been misread somewhere ("²" and "١" pass int()).
BAD = ("", "²", "١", "1.0", "-1", " 1", "a\x00b", str(2**63), "9" * 60, "consent", "ABCD-EFGH")


# What a console request could change, by the columns compared (login failures and the
# admin's own session left out, see above).
CONSOLE_TABLES = (
    (Participant.id,), (Assignment.id,), (Label.id,), (Plan.id,), (PlanSlot.id,), (StudyVersion.id,),
    (Study.id, Study.is_open, Study.current_phase),
    (Job.id, Job.status, Job.kind, Job.parameters),
    (JobTask.id, JobTask.status),
    (ModelVersion.id, ModelVersion.approved_at),
    (HumanModelVersion.id,),
    (Publication.id,),
    (User.id, User.role),
)


def console_state(engine: Engine) -> tuple[object, ...]:
    """What a console request could change: the small tables whole, the participants' by count."""
    return table_contents(engine, CONSOLE_TABLES)


def attacks(method: str, path: str, token: str) -> Iterator[tuple[str, str, bytes]]:
    """(method, url, body) with one path parameter or field bad and the rest valid."""
    params = [name for name in PATHS if "{" + name + "}" in path]
    fields = FIELDS[(method, path)]
    valid = {name: token if name == "csrf" else VALID.get(name, "x") for name in fields}
    for name in params + list(fields):
        for bad in (*BAD, "twice", "absent"):
            url = path
            for param in params:
                value = PATHS[param] if param != name else (PATHS[param] if bad in ("twice", "absent") else bad)
                url = url.replace("{" + param + "}", quote(value, safe="") or "x")
            pairs = [(field, value) for field, value in valid.items() if field != name]
            if name in fields and bad == "twice":
                pairs += [(name, valid[name]), (name, "1")]
            elif name in fields and bad != "absent":
                pairs.append((name, bad))
            elif name in params and bad in ("twice", "absent"):
                continue
            body = urlencode(pairs).encode()
            if method == "GET":
                yield method, url + ("?" + body.decode() if body else ""), b""
            else:
                yield method, url, body


@pytest.fixture
def admin(settings: Settings, client: TestClient) -> TestClient:
    """The car study with its answers, an admin logged in, and one queued retraining job (job 1)."""
    car_database(settings.database_url, answered=True)
    create_account(settings, "admin@example.org", "admin")
    admin = logged_in(client.app, "admin@example.org")
    started = admin.post("/admin/studies/car/retrain", data={"csrf": form_token(admin), "algorithm": "ridge"})
    assert started.status_code == 303, started.text
    return admin


def test_the_field_table_covers_every_console_route(client: TestClient) -> None:
    assert set(admin_routes(client.app)) - LEFT_OUT == set(FIELDS)


def test_no_5xx_and_no_change_on_4xx(admin: TestClient, engine: Engine) -> None:
    token = form_token(admin)
    send_attacks(admin, (a for route in sorted(FIELDS) for a in attacks(*route, token)),
                 lambda: console_state(engine))
    assert admin.get("/admin/studies/car").status_code == 200, "still logged in"
