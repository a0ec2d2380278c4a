"""What a newcomer sees of a study that is not offered, in a real browser: switched (by the CLI)
to a test phase without plans, the study leaves the landing page and its link explains why; both
pages pass the WCAG 2 A/AA audit, and the description reads as paragraphs. A participant who
consented while places were left but starts after the last went sees the "no places" page,
which passes the audit too and checks again by itself."""

from __future__ import annotations

import re
import shutil
from collections.abc import Iterator
from pathlib import Path

import httpx2
import pytest
from browser_support import REPO, LocalServer, audit, live_server

from app.pilot.server import cli

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def delivery_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalServer]:
    with live_server(tmp_path_factory.mktemp("offer"), studies=("studies/delivery",)) as live:
        yield live


def test_a_study_whose_phase_has_no_plans_is_not_offered(delivery_server: LocalServer,  # type: ignore[no-untyped-def]
                                                         browser) -> None:
    page = browser.new_page()
    page.goto(delivery_server.url)
    study = page.locator("li.study", has_text="Fetch delivery robot")
    assert study.locator(".study-text p").count() == 1 and study.locator(".study-text br").count() == 0
    assert "8 plans to label" in study.inner_text()

    cli(delivery_server.env, "study", "phase", "delivery", "test")
    page.goto(delivery_server.url)
    assert page.locator("li.study").count() == 0
    assert "No study is taking participants right now" in page.inner_text("main")
    audit(page, "the landing page with no study offered")

    response = page.goto(f"{delivery_server.url}/s/delivery?PROLIFIC_PID=late-one")
    assert response is not None and response.status == 410
    assert page.get_by_role("heading", level=1).inner_text() == "Nothing to label right now"
    assert page.get_by_role("button", name="I consent, continue").count() == 0
    audit(page, "the link of a study whose phase has no plans")
    cli(delivery_server.env, "study", "phase", "delivery", "train")


@pytest.fixture(scope="module")
def one_place_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalServer]:
    """The delivery study where one participant labels every training plan and each plan wants
    one participant: the first to start takes every place."""
    folder = tmp_path_factory.mktemp("one-place")
    study = folder / "delivery"
    shutil.copytree(REPO / "studies" / "delivery", study)
    train = {p.stem for p in (study / "problems" / "train").glob("*.pddl")}
    plans = sum(1 for p in (study / "plans").glob("*.plan") if p.name.split(".", 1)[0] in train)
    toml = study / "study.toml"
    text = re.sub(r"plans_per_participant = \d+", f"plans_per_participant = {plans}", toml.read_text())
    toml.write_text(re.sub(r"participants_per_plan = 2\b", "participants_per_plan = 1", text))
    with live_server(folder / "server", studies=(str(study),)) as live:
        yield live


def _take_every_place(url: str) -> None:
    """Another participant consents and starts, over plain form posts."""
    csrf = re.compile(r'name="csrf" value="([^"]+)"')
    with httpx2.Client(base_url=url, follow_redirects=True) as client:
        consent = client.get("/s/delivery?PROLIFIC_PID=first-one")
        instructions = client.post("/s/delivery/consent", data={
            "csrf": csrf.search(consent.text).group(1), "decision": "consent",  # type: ignore[union-attr]
            "PROLIFIC_PID": "first-one"})
        plan = client.post("/s/delivery/start", data={"csrf": csrf.search(instructions.text).group(1)})  # type: ignore[union-attr]
        assert "/plans/" in str(plan.url), plan.url


def test_a_participant_who_starts_after_the_last_place_went_waits_on_the_no_places_page(  # type: ignore[no-untyped-def]
        one_place_server: LocalServer, browser) -> None:
    page = browser.new_page()
    page.goto(f"{one_place_server.url}/s/delivery?PROLIFIC_PID=second-one")
    _take_every_place(one_place_server.url)
    page.get_by_role("button", name="I consent, continue").click()
    page.wait_for_url(re.compile(r"/instructions$"))
    page.get_by_role("button", name="Start labelling").click()
    page.wait_for_url(re.compile(r"/full$"))
    assert page.get_by_role("heading", level=1).inner_text() == "No places left right now"
    assert "Your consent is recorded" in page.inner_text("main")
    audit(page, "the no-places page")
    # It checks again by itself, and on request: the same page while no place is free.
    page.get_by_role("link", name="Check again now").click()
    page.wait_for_url(re.compile(r"/full$"))
    assert Path(page.url).name == "full"
