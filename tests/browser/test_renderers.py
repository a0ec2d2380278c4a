"""The study renderers in Chromium: every frame of every shipped plan of both studies keeps every
car (and the delivery robot's drawing) inside the picture, and a renderer that throws is never
silently replaced by the generic drawing.

Each plan's animation is read from the database the live server imported, and drawn frame by
frame with the renderers the plan page loads; each car's bounding box (the `g.car` groups, the
autonomous one included) must lie within the SVG's viewBox, mapped to the page by the SVG's own
transform.
"""

from __future__ import annotations

import re
from typing import Any

import pytest
from browser_support import LiveServer
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.models import Plan, StudyVersion

pytestmark = pytest.mark.browser

# Draws every frame of every plan given; returns the cars found outside the viewBox.
DRAW_ALL = """
(plans) => {
  const problems = [];
  const svg = document.getElementById("probe");
  for (const plan of plans) {
    const renderer = window.ExplicableRenderers.get(plan.renderer);
    const data = plan.animation;
    const states = [new Set(data.initial)];
    for (const step of data.steps) {
      const next = new Set(states[states.length - 1]);
      step.deleted.forEach(a => next.delete(a));
      step.added.forEach(a => next.add(a));
      states.push(next);
    }
    renderer.setup(svg, data);
    for (let k = 0; k <= data.steps.length; k++) {
      const frame = k === 0 ? null : data.steps[k - 1];
      renderer.draw(svg, {step: k, total: data.steps.length, state: states[k],
        previous: k === 0 ? null : states[k - 1], action: frame ? frame.action : null,
        added: frame ? frame.added : [], deleted: frame ? frame.deleted : []});
      const view = svg.viewBox.baseVal, ctm = svg.getScreenCTM();
      const corner = (x, y) => new DOMPoint(x, y).matrixTransform(ctm);
      const a = corner(view.x, view.y), b = corner(view.x + view.width, view.y + view.height);
      const cars = svg.querySelectorAll("g.car");
      if (plan.renderer === "car" && !svg.querySelector("g.car.ego")) {
        problems.push(`${plan.key} step ${k}: no autonomous car drawn`);
      }
      cars.forEach((car, i) => {
        const r = car.getBoundingClientRect();
        if (r.left < a.x - 0.5 || r.top < a.y - 0.5 || r.right > b.x + 0.5 || r.bottom > b.y + 0.5) {
          problems.push(`${plan.key} step ${k}: ${car.getAttribute("class")} #${i} at ` +
                        `(${Math.round(r.left - a.x)}, ${Math.round(r.top - a.y)})-` +
                        `(${Math.round(r.right - a.x)}, ${Math.round(r.bottom - a.y)}) leaves ` +
                        `${Math.round(b.x - a.x)}x${Math.round(b.y - a.y)}`);
        }
      });
    }
  }
  return problems;
}
"""


def shipped_plans(server: LiveServer) -> list[dict[str, object]]:
    engine = create_engine(server.database_url)
    with Session(engine) as s:
        rows = s.execute(select(Plan.key, Plan.animation, StudyVersion.settings)
                         .join(StudyVersion, StudyVersion.id == Plan.study_version_id).order_by(Plan.key)).all()
    engine.dispose()
    return [{"key": key, "animation": animation, "renderer": settings["renderer"]} for key, animation, settings in rows]


def probe_page(browser: Any, server: LiveServer) -> Any:
    page = browser.new_page()
    page.goto(f"{server.url}/")
    page.evaluate("""() => {
      document.body.innerHTML = '<svg id="probe" viewBox="0 0 800 420" width="800" height="420" ' +
        'preserveAspectRatio="xMidYMid meet" xmlns="http://www.w3.org/2000/svg"></svg>';
    }""")
    for name in ("registry", "generic", "car", "delivery"):
        page.add_script_tag(url=f"{server.url}/static/js/renderers/{name}.js")
    return page


def test_every_frame_of_every_shipped_plan_keeps_every_car_inside_the_picture(server: LiveServer,
                                                                               browser: Any) -> None:
    plans = shipped_plans(server)
    renderers = {p["renderer"] for p in plans}
    assert renderers == {"car", "delivery"} and len(plans) > 60
    page = probe_page(browser, server)
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    problems = page.evaluate(DRAW_ALL, plans)
    assert not errors, errors
    assert not problems, "\n".join(problems[:40])
    # The regression the issue names: the first four-way-stop problem at step 0 shows the red car.
    first = [p for p in plans if str(p["key"]).startswith("four-way-stop-1.")]
    assert first and page.evaluate(DRAW_ALL, first[:1]) == []


def test_the_probe_catches_a_car_outside_the_picture(server: LiveServer, browser: Any) -> None:
    """The check itself can fail: a renderer that draws a car below the picture is reported."""
    page = probe_page(browser, server)
    page.evaluate("""() => window.ExplicableRenderers.register("offside", {
      setup() {}, draw(svg) {
        window.ExplicableRenderers.svg.clear(svg);
        const g = window.ExplicableRenderers.svg.el("g", {"class": "car ego", transform: "translate(400,440)"}, svg);
        window.ExplicableRenderers.svg.el("rect", {x: -20, y: -10, width: 40, height: 20}, g);
      }})""")
    plan = shipped_plans(server)[0] | {"renderer": "offside"}
    problems = page.evaluate(DRAW_ALL, [plan])
    assert problems and all("leaves 800x420" in p for p in problems)


def _open_plan(browser: Any, server: LiveServer, slug: str, pid: str) -> Any:
    page = browser.new_page()
    page.goto(f"{server.url}/s/{slug}?PROLIFIC_PID={pid}")
    page.get_by_role("button", name="I consent, continue").click()
    page.get_by_role("button", name="Start labelling").click()
    page.wait_for_url(re.compile(r"/plans/\d+$"))
    return page


@pytest.mark.parametrize("slug", ["car", "delivery"])
def test_the_plan_page_draws_with_the_studys_renderer(server: LiveServer, browser: Any, slug: str) -> None:
    page = _open_plan(browser, server, slug, f"renderer-{slug}")
    console_errors: list[str] = []
    page.on("console", lambda m: console_errors.append(m.text) if m.type == "error" else None)
    page.locator("body").click(position={"x": 5, "y": 5})
    for _ in range(3):
        page.keyboard.press("ArrowRight")
    page.wait_for_selector("#stage-svg > *")
    assert page.locator("#stage-svg[data-renderer-fallback]").count() == 0
    assert page.locator("#renderer-fallback").count() == 0 and not console_errors, console_errors


def test_a_renderer_that_throws_falls_back_visibly(server: LiveServer, browser: Any) -> None:
    page = browser.new_page()
    console_errors: list[str] = []
    page.on("console", lambda m: console_errors.append(m.text) if m.type == "error" else None)
    # Break the car renderer before plan.js runs: its draw throws on every frame.
    page.add_init_script("""
      Object.defineProperty(window, "ExplicableRenderers", {configurable: true, set(v) {
        const register = v.register;
        v.register = (name, r) => register(name, name !== "car" ? r
          : {setup: r.setup, draw() { throw new Error("boom"); }});
        Object.defineProperty(window, "ExplicableRenderers", {value: v, writable: true, configurable: true});
      }});""")
    page.goto(f"{server.url}/s/car?PROLIFIC_PID=renderer-broken")
    page.get_by_role("button", name="I consent, continue").click()
    page.get_by_role("button", name="Start labelling").click()
    page.wait_for_url(re.compile(r"/plans/\d+$"))
    page.wait_for_selector("#renderer-fallback")
    assert page.locator("#stage-svg").get_attribute("data-renderer-fallback") == "car"
    assert any("renderer 'car' failed" in e for e in console_errors), console_errors
