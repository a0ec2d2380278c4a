"""What a newcomer sees of a study that is not offered, in a real browser: switched (by the CLI)
to a test phase without plans, the study leaves the landing page and its link explains why; both
pages pass the WCAG 2 A/AA audit, and the description reads as paragraphs."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from browser_support import LocalServer, audit, live_server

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
