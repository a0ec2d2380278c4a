"""The dashboard's figures: progress per phase, plan and participant, the reason a study is not
offered, and Krippendorff's alpha of the labels (and when it is undefined)."""

from __future__ import annotations

import pytest
from admin_support import car_database, create_account, form_token, logged_in, table1_answers, take_part
from fastapi.testclient import TestClient
from webtest_support import Walker, import_into, tiny_study

from app.config import Settings
from app.db import make_engine, make_session_factory
from app.services import dashboard
from app.services.agreement import nominal_alpha


def test_alpha_matches_a_hand_computation_and_says_when_it_is_undefined() -> None:
    # Two participants, four actions: 1 1 0 0 against 1 1 0 1. Coincidences o11=4, o00=2,
    # o01=o10=1; D_o = 2/8, D_e = 2*5*3/(8*7); alpha = 1 - D_o/D_e = 8/15.
    labels = [("a", u, v) for u, v in enumerate((1, 1, 0, 0))] + [("b", u, v) for u, v in enumerate((1, 1, 0, 1))]
    alpha = nominal_alpha(labels)
    assert alpha.value == pytest.approx(8 / 15) and (alpha.labels, alpha.units) == (8, 4)
    agree = nominal_alpha([("a", 0, 1), ("b", 0, 1), ("a", 1, 0), ("b", 1, 0)])
    assert agree.value == pytest.approx(1.0)
    same = nominal_alpha([("a", 0, 1), ("b", 0, 1)])
    assert same.value is None and same.reason == "every label has the same value"
    alone = nominal_alpha([("a", 0, 1), ("b", 1, 0)])
    assert alone.value is None and alone.units == 0 and "two participants" in (alone.reason or "")


def test_progress_per_phase_plan_and_participant(settings: Settings, client: TestClient) -> None:
    package = car_database(settings.database_url, answered=False)
    take_part(TestClient(client.app, follow_redirects=False), "car", "done-1", table1_answers(package, 0), label=1)
    take_part(TestClient(client.app, follow_redirects=False), "car", "done-2", table1_answers(package, 1), label=0)
    Walker(TestClient(client.app, follow_redirects=False), slug="car", pid="midway").first_plan()
    engine = make_engine(settings)
    with make_session_factory(engine)() as session:
        view = dashboard.dashboard(session, slug="car")
        rows = dashboard.study_list(session)
    engine.dispose()
    train, test = view.phases
    assert (train.phase, train.plans, train.target, train.collected, train.active) == (
        "train", len(package.plans), 4 * len(package.plans), 2, 1)
    assert (train.started, train.finished) == (3, 2) and (test.plans, test.target) == (0, 0)
    assert sorted(p.stage for p in view.participants) == ["completed", "completed", "labelling"]
    assert {p.percent for p in view.participants if p.stage == "completed"} == {100}
    assert all(p.pseudonym.startswith("P") and "done" not in p.pseudonym for p in view.participants)
    assert sum(p.collected for p in view.plans) == 2 and sum(p.active for p in view.plans) == 1
    assert view.answers_participants == 2 and view.unavailable is None
    assert view.alpha.value is None  # two participants, two different plans: nothing to agree on yet
    assert [(r.slug, r.started, r.finished, r.collected, r.target, r.human_version) for r in rows] == [
        ("car", 3, 2, 2, 4 * len(package.plans), None)]


def test_a_study_whose_phase_has_no_plans_says_why_it_is_not_offered(settings: Settings,
                                                                     client: TestClient) -> None:
    car_database(settings.database_url, answered=False)
    create_account(settings, "admin@example.org", "admin")
    admin = logged_in(client.app, "admin@example.org")
    assert "has no plans" not in admin.get("/admin").text
    assert admin.post("/admin/studies/car/phase", data={"csrf": form_token(admin), "phase": "test"}).status_code == 303
    assert "The test phase has no plans in version 1" in admin.get("/admin").text
    page = admin.get("/admin/studies/car").text
    assert "Not offered to newcomers: The test phase has no plans in version 1" in page
    closed = admin.post("/admin/studies/car/open", data={"csrf": form_token(admin), "state": "closed"})
    assert closed.status_code == 303 and "The study is closed to new participants" in admin.get("/admin").text
    live = admin.get("/admin/studies/car/live")
    assert live.status_code == 200 and live.text.lstrip().startswith('<div id="live"')
    assert admin.get("/admin/studies/nope").status_code == 404



def test_alpha_on_the_dashboard_rests_on_the_labels_stored(settings: Settings, client: TestClient) -> None:
    """The tiny study (6 plans, k=2, 3 plans each): the first two participants share no plan,
    the next two label the same plans as them but always the other way: alpha < 0, over all
    the labels of the four."""
    import_into(settings, tiny_study(plans=6, k=2, n=3))
    for pid, value in (("a", 1), ("b", 1), ("c", 0), ("d", 0)):
        walker = Walker(TestClient(client.app, follow_redirects=False), pid=pid)
        page = walker.first_plan()
        while "/plans/" in str(page.url):
            page = walker.follow(walker.label_and_submit(page, value=value))
    engine = make_engine(settings)
    with make_session_factory(engine)() as session:
        view = dashboard.dashboard(session, slug="tiny")
    engine.dispose()
    labels = sum(p.steps * p.collected for p in view.plans)
    assert view.alpha.value is not None and view.alpha.value < 0
    assert view.alpha.labels == labels and view.alpha.units == sum(p.steps for p in view.plans)
    assert all(p.collected == 2 and p.alpha.value is not None and p.alpha.value < 0 for p in view.plans)
