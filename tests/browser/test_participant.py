"""Participants in a real browser (Debian Chromium via Playwright) against a real server.

- one participant walks the whole car study by keyboard (step, label, submit; questionnaire;
  completion code), and the database then holds exactly what they did;
- a reload mid-plan keeps the ticked labels (and their steps stay labellable);
- two browsers arriving at once get balanced, disjoint assignments;
- screenshots of the car and the delivery plan pages go to tests/artifacts/.
"""

from __future__ import annotations

import re
from collections import Counter

import pytest
from browser_support import ARTIFACTS, REPO, LocalServer, audit, open_browser
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.models import Assignment, Label, Participant, PlanSlot, QuestionnaireAnswer, StepShown

pytestmark = pytest.mark.browser


def db(server: LocalServer) -> Session:
    return Session(create_engine(server.database_url))


def consent_and_start(page, server: LocalServer, slug: str, pid: str, *,  # type: ignore[no-untyped-def]
                      check_access: bool = False) -> None:
    """Open the study link, consent, start; with `check_access`, audit each page on the way."""
    page.goto(f"{server.url}/s/{slug}?PROLIFIC_PID={pid}&STUDY_ID=s1&SESSION_ID=x1")
    if check_access:
        audit(page, f"the {slug} consent page")
    page.get_by_role("button", name="I consent, continue").click()
    page.wait_for_url(re.compile(r"/instructions$"))
    if check_access:
        audit(page, f"the {slug} instructions page")
    page.get_by_role("button", name="Start labelling").click()
    page.wait_for_url(re.compile(r"/plans/\d+$"))
    if check_access:
        audit(page, f"a {slug} plan page before any step is shown")


def step_count(page) -> int:  # type: ignore[no-untyped-def]
    return page.locator("#steps > li").count()


def watch_and_label(page, step: int, key: str) -> None:  # type: ignore[no-untyped-def]
    """Show `step` with the keyboard, wait until it is labellable, label it with `key`."""
    page.keyboard.press("ArrowRight")
    page.wait_for_selector(f"#step-{step} fieldset:not([disabled])")
    page.keyboard.press(key)
    page.wait_for_selector(f"#status-{step}.saved")


def label_plan(page, *, pattern: str = "ei", screenshot: str | None = None) -> list[int]:  # type: ignore[no-untyped-def]
    """Label every action of the open plan; returns the values given (1 explicable, 0 not)."""
    page.locator("body").click(position={"x": 5, "y": 5})
    values = []
    total = step_count(page)
    for step in range(1, total + 1):
        key = pattern[(step - 1) % len(pattern)]
        watch_and_label(page, step, key)
        values.append(1 if key == "e" else 0)
        if screenshot and step == min(3, total):
            ARTIFACTS.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(ARTIFACTS / screenshot), full_page=True)
    assert page.locator("#submit-plan").is_enabled()
    return values


def test_whole_car_study_is_stored(server: LocalServer, browser) -> None:  # type: ignore[no-untyped-def]
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(server.url)
    audit(page, "the landing page")
    consent_and_start(page, server, "car", "walker-one", check_access=True)
    given: dict[str, list[int]] = {}
    plans_seen = 0
    while re.search(r"/plans/\d+$", page.url):
        plans_seen += 1
        assignment_id = page.url.rsplit("/", 1)[1]
        assert page.locator("#submit-plan").is_disabled()
        given[assignment_id] = label_plan(page, pattern="eei" if plans_seen % 2 else "ie",
                                          screenshot="car-plan.png" if plans_seen == 1 else None)
        if plans_seen == 1:
            audit(page, "a car plan page with every step labelled")
        with page.expect_navigation():
            page.locator("#submit-plan").click()
    assert plans_seen == 8
    assert page.url.endswith("/questionnaire")
    audit(page, "the questionnaire")
    questions = page.locator("fieldset.question")
    question_count = questions.count()
    for i in range(question_count):
        questions.nth(i).locator("input[type=radio]").nth(i % 2).check()
    page.get_by_role("button", name="Submit answers").click()
    page.wait_for_url(re.compile(r"/done$"))
    audit(page, "the completion page")
    code = page.locator("#completion-code").inner_text().strip()
    assert code and not errors, errors
    with db(server) as s:
        p = s.scalar(select(Participant).where(Participant.external_id == "walker-one"))
        assert (p.stage, p.completion_code, p.prolific_study_id, p.prolific_session_id) == ("completed", code, "s1", "x1")
        assignments = s.scalars(select(Assignment).where(Assignment.participant_id == p.id)).all()
        assert len(assignments) == 8 and {a.status for a in assignments} == {"completed"}
        for a in assignments:
            labels = s.scalars(select(Label).where(Label.assignment_id == a.id).order_by(Label.step)).all()
            assert [label.value for label in labels] == given[str(a.id)]
            assert [label.action for label in labels] == list(a.plan.steps)
            shown = s.scalars(select(StepShown).where(StepShown.assignment_id == a.id)).all()
            assert len(shown) == len(a.plan.steps)
            assert all(label.shown_at <= label.labelled_at for label in labels)
        answers = s.scalars(select(QuestionnaireAnswer).where(QuestionnaireAnswer.participant_id == p.id)).all()
        assert len(answers) == question_count == 8
    # Coming back to the link after finishing shows the completion page again, not a restart.
    page.goto(f"{server.url}/s/car?PROLIFIC_PID=walker-one")
    assert page.url.endswith("/done")


def test_reload_mid_plan_keeps_ticked_labels(server: LocalServer, browser) -> None:  # type: ignore[no-untyped-def]
    page = browser.new_page()
    consent_and_start(page, server, "car", "reloader")
    page.locator("body").click(position={"x": 5, "y": 5})
    watch_and_label(page, 1, "e")
    watch_and_label(page, 2, "i")
    url = page.url
    page.reload()
    assert page.url == url
    assert page.locator("input[name=label-1][value='1']").is_checked()
    assert page.locator("input[name=label-2][value='0']").is_checked()
    # (Playwright judges inputs, not fieldsets: an input in a disabled fieldset is disabled.)
    assert page.locator("input[name=label-1]").first.is_enabled()
    assert page.locator("input[name=label-2]").first.is_enabled()
    assert page.locator("input[name=label-3]").first.is_disabled()
    assert page.locator("#labelled-count").inner_text().startswith("2 of")
    # A second tab resumes the same plan with the same labels.
    tab = browser.new_page()
    tab.goto(f"{server.url}/s/car")
    assert tab.url == url and tab.locator("input[name=label-2][value='0']").is_checked()


def test_two_browsers_arriving_at_once_get_balanced_plans(server: LocalServer, playwright_driver) -> None:  # type: ignore[no-untyped-def]
    with open_browser(playwright_driver) as first, open_browser(playwright_driver) as second:
        pages = []
        for context, pid in ((first, "twin-a"), (second, "twin-b")):
            page = context.new_page()
            page.goto(f"{server.url}/s/car?PROLIFIC_PID={pid}")
            page.get_by_role("button", name="I consent, continue").click()
            page.wait_for_url(re.compile(r"/instructions$"))
            pages.append(page)
        # Both press "Start labelling" at the same moment: submit both forms without waiting.
        for page in pages:
            page.evaluate("document.querySelector('form[action$=\"/start\"]').requestSubmit()")
        for page in pages:
            page.wait_for_url(re.compile(r"/plans/\d+$"))
    with db(server) as s:
        got = {}
        for pid in ("twin-a", "twin-b"):
            p = s.scalar(select(Participant).where(Participant.external_id == pid))
            got[pid] = {a.plan_id for a in s.scalars(select(Assignment).where(Assignment.participant_id == p.id))}
        assert len(got["twin-a"]) == len(got["twin-b"]) == 8
        assert not got["twin-a"] & got["twin-b"], "the second arrival should get the least-filled plans"
        held = Counter(slot.plan_id for slot in s.scalars(select(PlanSlot).where(PlanSlot.assignment_id.is_not(None))))
        assert max(held.values()) <= 4


def test_delivery_plan_page_screenshot(server: LocalServer, browser) -> None:  # type: ignore[no-untyped-def]
    assert (REPO / "studies" / "delivery" / "study.toml").is_file(), "studies/delivery is not there yet"
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    consent_and_start(page, server, "delivery", "delivery-shot", check_access=True)
    label_plan(page, screenshot="delivery-plan.png")
    audit(page, "a delivery plan page with every step labelled")
    assert (ARTIFACTS / "delivery-plan.png").stat().st_size > 10_000
    assert not errors, errors


def test_label_saved_after_the_connection_comes_back(server: LocalServer, browser) -> None:  # type: ignore[no-untyped-def]
    page = browser.new_page()
    consent_and_start(page, server, "car", "offline")
    page.locator("body").click(position={"x": 5, "y": 5})
    watch_and_label(page, 1, "e")
    page.keyboard.press("ArrowRight")
    page.wait_for_selector("#step-2 fieldset:not([disabled])")
    browser.set_offline(True)
    page.keyboard.press("i")
    page.wait_for_selector("#status-2.failed")
    assert "retrying" in page.locator("#status-2").inner_text()
    assert page.locator("#connection").is_visible()
    assert page.locator("#submit-plan").is_disabled()
    browser.set_offline(False)
    page.wait_for_selector("#status-2.saved", timeout=20_000)
    assert page.locator("#connection").is_hidden()
    assignment = int(page.url.rsplit("/", 1)[1])
    with db(server) as s:
        labels = s.scalars(select(Label).where(Label.assignment_id == assignment).order_by(Label.step)).all()
        assert [(label.step, label.value) for label in labels] == [(1, 1), (2, 0)]


def test_pages_run_under_the_content_security_policy(server: LocalServer, browser) -> None:  # type: ignore[no-untyped-def]
    """The CSP allows only the site's own scripts and styles: nothing on the participant pages
    may be refused (an inline script or style would be, and the animation would not run)."""
    page = browser.new_page()
    refused: list[str] = []
    page.on("console", lambda message: refused.append(message.text)
            if "Content Security Policy" in message.text or "Content-Security-Policy" in message.text else None)
    consent_and_start(page, server, "car", "csp-check")
    page.wait_for_selector("#stage-svg *")  # the renderer drew the scene: plan.js ran
    page.locator("body").click(position={"x": 5, "y": 5})
    watch_and_label(page, 1, "e")
    assert page.locator("#resume-code").inner_text()
    page.goto(f"{server.url}/s/car/resume")
    assert refused == []


def test_the_resume_pages_let_the_owner_of_a_pid_in_and_pass_the_audit(server: LocalServer,  # type: ignore[no-untyped-def]
                                                                      playwright_driver) -> None:
    """Someone with the same PROLIFIC_PID on another device is asked for the resume code (that
    page and the plain "continue with a code" page pass the audit); the code lets them go on
    where they were."""
    with open_browser(playwright_driver) as first, open_browser(playwright_driver) as second:
        own = first.new_page()
        own.goto(f"{server.url}/s/car?PROLIFIC_PID=two-devices")
        own.get_by_role("button", name="I consent, continue").click()
        own.wait_for_url(re.compile(r"/instructions$"))
        code = own.locator("#resume-code").inner_text().strip()

        other = second.new_page()
        other.goto(f"{server.url}/s/car/resume")
        assert other.get_by_role("heading", level=1).inner_text() == "Continue with your resume code"
        audit(other, "the resume page")
        other.goto(f"{server.url}/s/car?PROLIFIC_PID=two-devices")
        other.get_by_role("button", name="I consent, continue").click()
        assert "already started with this Prolific ID" in other.inner_text("main")
        assert other.locator("#resume-code").count() == 0  # a PID alone shows nobody's code
        audit(other, "the resume page after consenting with a PID that has a participant")
        other.get_by_label("Resume code").fill(code)
        other.get_by_role("button", name="Continue").click()
        other.wait_for_url(re.compile(r"/instructions$"))
        assert other.locator("#resume-code").inner_text().strip() == code
