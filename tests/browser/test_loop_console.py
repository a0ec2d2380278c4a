"""The loop in Chromium, from the dashboard: approve M_H, retrain, approve the model, generate,
change a pick, publish, run the test phase, read the results, and cancel a generation.

A real server (`explicable serve`, its job worker beside it) holds the car study; simulated
participants label and answer over HTTP with plain form posts (`app.pilot.crowd`). The admin does
every step in the browser: each job's page shows a progress bar that moves while the job runs
(htmx polling, no reload) and the page reloads with the job's results once it has finished. A
cancelled generation stops within seconds and keeps the plans found so far. Every page passes
axe-core's WCAG 2 A/AA audit, and every figure is an image that loads.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from browser_support import ARTIFACTS, REPO, audit, live_server

from app.pilot.crowd import run_crowd
from app.pilot.server import LocalServer, cli
from planner.simulated_participants import TrueModel, population
from planner.study import load_study, reference_human

pytestmark = [pytest.mark.browser, pytest.mark.slow]

ADMIN, PASSWORD = "loop-admin@example.org", "loop browser test password"
TERMINAL = ("succeeded", "failed", "cancelled")


@pytest.fixture(scope="module")
def car_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalServer]:
    with live_server(tmp_path_factory.mktemp("loop"), studies=("studies/car",)) as live:
        cli(live.env, "user", "create", ADMIN, "--role", "admin", "--password-stdin", stdin=PASSWORD + "\n", cwd=REPO)
        yield live


def crowd(server: LocalServer, n: int, seed: int, prefix: str) -> None:
    study = load_study(REPO / "studies" / "car")
    truth, _ = reference_human(study)
    model = TrueModel.of("reference", truth, robot=study.robot, base=study.human, mapping=study.mapping,
                         questions=study.questionnaire)
    done = run_crowd(server.url, slug="car", people=population([(model, 1.0)], n, noise=0.1, seed=seed),
                     problems=[p.problem for p in study.problems], pid_prefix=prefix)
    assert all(o.stage == "completed" for o in done)


def progress(page: Any) -> tuple[str, int]:
    """(status, percent) as the job page shows them now."""
    return (page.locator("#job-status").inner_text(),
            int(page.locator("#job-progress").get_attribute("value")))


def watch_job(page: Any, *, timeout: float) -> list[tuple[str, int]]:
    """The job page's (status, percent) every 0.2 s until it reads finished; the job page reloads
    itself then (HX-Refresh), so wait for the reloaded page before reading results."""
    seen: list[tuple[str, int]] = []
    deadline = time.monotonic() + timeout
    while True:
        try:
            now = progress(page)
        except Exception:  # the page is reloading between two reads
            time.sleep(0.2)
            continue
        if not seen or seen[-1] != now:
            seen.append(now)
        if now[0] in TERMINAL:
            break
        assert time.monotonic() < deadline, f"job still {now} after {timeout:g} s: {seen}"
        time.sleep(0.2)
    page.wait_for_load_state("load")
    return seen


def figures_load(page: Any) -> None:
    images = page.locator("img.figure")
    assert images.count() > 0
    for i in range(images.count()):
        images.nth(i).scroll_into_view_if_needed()
        assert page.evaluate("(img) => img.complete && img.naturalWidth > 0", images.nth(i).element_handle()), \
            images.nth(i).get_attribute("src")


def log_in(page: Any, server: LocalServer) -> None:
    page.goto(f"{server.url}/admin/login")
    page.get_by_label("Email").fill(ADMIN)
    page.get_by_label("Password").fill(PASSWORD)
    page.get_by_role("button", name="Log in").click()
    page.wait_for_url(f"{server.url}/admin")


def screenshot(page: Any, name: str) -> None:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / name), full_page=True)


def start(page: Any, button: str) -> int:
    page.get_by_role("button", name=button).click()
    page.wait_for_url("**/admin/jobs/*")
    return int(page.url.rsplit("/", 1)[1])


def test_the_admin_runs_the_loop_from_the_dashboard(car_server: LocalServer, browser: Any) -> None:
    crowd(car_server, 12, seed=0, prefix="train")
    page = browser.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    log_in(page, car_server)
    page.goto(f"{car_server.url}/admin/studies/car/human-model")
    page.get_by_role("button", name="Approve as version 1").click()
    page.wait_for_url("**/human-models/1")

    page.goto(f"{car_server.url}/admin/studies/car")
    page.get_by_role("link", name="Models, plans and jobs").click()
    page.wait_for_url("**/admin/studies/car/loop")
    audit(page, "the loop page before any job")
    assert "No model trained yet" in page.locator("#model-list").inner_text()
    assert "Approve a model version first" in page.locator("#generate").inner_text()

    # Retrain: the job page follows the job to its end and then shows the model version.
    page.get_by_label("Algorithm", exact=True).select_option("decision_tree")
    retrain = start(page, "Start retraining")
    seen = watch_job(page, timeout=300)
    assert seen[-1] == ("succeeded", 100), seen
    page.locator("#r2-table").wait_for()
    assert page.locator("#r2-table tbody tr").count() == 1
    assert page.locator("#r2-table tr[data-algorithm=decision_tree]").count() == 1
    # Every training problem has samples, except any the approved M_H cannot solve: with twelve
    # people the car's undecided q7 can keep "always", which strands move-over-2 (left out, said so).
    skipped = page.locator("#skipped-problems")
    left_out = skipped.inner_text().count("move-over-2") if skipped.count() else 0
    assert page.locator("#per-problem tbody tr").count() + left_out == 16
    figures_load(page)
    audit(page, f"the retraining job's page (job {retrain})")
    screenshot(page, "retraining-job.png")
    page.get_by_role("button", name="Approve model version 1 for generation").click()
    page.wait_for_url("**/loop#models")
    assert "in use for generation" in page.locator("#model-list tr[data-model='1']").inner_text()

    # Generate: one task per test problem; the bar moves while the worker goes through them.
    page.get_by_label("Seconds of search per test problem").fill("3")
    generation = start(page, "Start generation")
    seen = watch_job(page, timeout=600)
    assert seen[-1] == ("succeeded", 100), seen
    running = [pct for status, pct in seen if status == "running"]
    assert len(running) >= 3 and running == sorted(running) and 0 < running[1] < 100, \
        f"the progress bar moved in steps: {seen}"
    page.locator("#problems").wait_for()
    rows = page.locator("#problems tbody tr")
    assert rows.count() == 13
    figures_load(page)
    audit(page, f"the generation job's page (job {generation})")
    screenshot(page, "generation-job.png")
    # The admin changes one pick, to another candidate of that problem.
    table = page.locator("section.problem").filter(has=page.locator("tr[data-choice]:not(.wins) button")).first
    problem = table.get_attribute("id").removeprefix("problem-")
    before = page.locator(f"#problems tr[data-problem='{problem}'] .pick").inner_text()
    table.locator("summary").first.click()
    table.locator("tr[data-choice]:not(.wins) button").first.click()
    page.wait_for_url(f"**/admin/jobs/{generation}#problem-{problem}")
    after = page.locator(f"#problems tr[data-problem='{problem}'] .pick").inner_text()
    assert "(by hand)" in after and after != before
    page.get_by_role("button", name="Publish these picks as the test phase").click()
    page.wait_for_url("**/loop#publish")
    published = page.locator("#published").inner_text()
    assert f"generation job {generation}" in published and f"by {ADMIN}" in published
    assert page.locator("#phase").inner_text() == "test"
    audit(page, "the loop page after publishing")
    screenshot(page, "loop.png")

    # The test phase, and its results.
    crowd(car_server, 6, seed=1, prefix="test")
    page.goto(f"{car_server.url}/admin/studies/car/results")
    audit(page, "the results page")
    screenshot(page, "results.png")
    assert page.locator("#results-table tbody tr").count() == 13
    for role in ("explicable", "optimal"):
        counts = [int(n) for n in page.locator(f"#results-table .n-{role}").all_inner_texts()]
        assert all(n > 0 for n in counts) and sum(counts) > 0, (role, counts)
    assert "Wilcoxon" in page.locator("#comparison").inner_text()
    figures_load(page)

    # A second generation with a long search, cancelled: it stops and keeps what it found.
    page.goto(f"{car_server.url}/admin/studies/car/loop")
    page.get_by_label("Seconds of search per test problem").fill("60")
    cancelled = start(page, "Start generation")
    deadline = time.monotonic() + 120
    while page.locator(f"#tasks tr[data-task] >> text=succeeded").count() < 1:
        assert time.monotonic() < deadline, "no problem finished within 120 s"
        time.sleep(0.3)
    clicked = time.monotonic()
    page.get_by_role("button", name="Cancel the job").click()
    seen = watch_job(page, timeout=30)
    assert seen[-1][0] == "cancelled", seen
    assert time.monotonic() - clicked < 15, "the job stopped within seconds of the cancel"
    page.locator("#problems").wait_for()
    kept = page.locator("#problems tbody tr").count()
    assert 1 <= kept < 13, f"the partial result holds the problems done so far ({kept})"
    assert "cancelled" in page.locator("#generation-result .notice").first.inner_text()
    audit(page, f"the cancelled generation's page (job {cancelled})")
    assert page.get_by_role("button", name="Run it again").count() == 1
    assert not errors, errors


def test_a_pilot_sweep_runs_as_a_job_from_the_loop_page(car_server: LocalServer, browser: Any) -> None:
    """Two pilots (3 and 4 training participants) on throwaway copies of the study, one task each
    on the job worker: the job page lists both runs with their reports and the power curve."""
    page = browser.new_page()
    log_in(page, car_server)
    page.goto(f"{car_server.url}/admin/studies/car/loop")
    page.get_by_label("Test participants").fill("2")
    page.get_by_label("Pilot: search seconds per test problem").fill("1")
    page.get_by_label("Sweep: training participant counts").fill("3, 4")
    page.get_by_label("Pilot: retraining algorithm").select_option("decision_tree")
    job = start(page, "Start the pilot")
    seen = watch_job(page, timeout=600)
    assert seen[-1] == ("succeeded", 100), seen
    page.locator("#pilot-runs").wait_for()
    runs = page.locator("#pilot-runs tbody tr")
    assert [runs.nth(i).get_attribute("data-run") for i in range(runs.count())] == ["n3-s0", "n4-s0"]
    for i in range(2):
        recovered, decided = runs.nth(i).locator(".recovered").inner_text().split(" of ")
        assert int(decided) == 7 and 0 <= int(recovered) <= 7
    figures_load(page)
    audit(page, f"the pilot job's page (job {job})")
    page.get_by_role("link", name="report n4-s0").click()
    page.wait_for_url(f"**/admin/jobs/{job}/reports/n4-s0.html")
    assert "questions" in page.content().lower()
