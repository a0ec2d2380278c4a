"""One simulated participant taking part in a live study through its pages.

It does what a person in a browser does, in the same requests the page's script makes: opens the
study link with Prolific's parameters, consents, starts, and on each plan page reports every step
as shown (after a dwell time, as watching the animation takes), ticks each label as it goes,
submits the plan, then answers the questionnaire. What to answer comes from its
`planner.simulated_participants.SimulatedParticipant`; which problem a plan page shows is read
from the page itself (its initial state and goal), as a person reads it.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from app.pilot.browser import FormBrowser, Page, PilotHTTPError
from planner.pddl.model import Problem
from planner.simulated_participants import SimulatedParticipant

__all__ = ["Outcome", "take_part"]

_PLAN_PATH = re.compile(r"/plans/(\d+)$")
_CODE = re.compile(r'id="completion-code"[^>]*>\s*([^<\s][^<]*?)\s*<')


@dataclass
class Outcome:
    """What one simulated participant did, as the server acknowledged it."""

    pid: str
    stage: str = "started"                 # "completed", "no_places", "not_offered" or "started"
    completion_code: str | None = None
    labels: dict[str, list[int]] = field(default_factory=dict)   # plan key -> label per step
    answers: dict[str, str] = field(default_factory=dict)        # question id -> option value
    requests: int = 0


def take_part(browser: FormBrowser, *, slug: str, who: SimulatedParticipant, problems: Sequence[Problem],
              pid: str, dwell: tuple[float, float] = (0.0, 0.0),
              sleep: Callable[[float], None] = time.sleep, max_pages: int = 500) -> Outcome:
    """Walk the whole study as `who`; returns what was done. Raises `PilotHTTPError` on an error
    answer, and when the pages lead nowhere known within `max_pages` pages."""
    outcome = Outcome(pid)
    try:
        page = browser.get(f"/s/{slug}", params={"PROLIFIC_PID": pid, "STUDY_ID": f"pilot-{slug}",
                                                  "SESSION_ID": f"{pid}-session"})
    except PilotHTTPError as error:
        if error.status != 410:
            raise
        # The link takes no newcomers (closed, every place taken, or nothing to label in this
        # phase): what a person arriving now would be told, not a fault of the pilot.
        outcome.stage, outcome.requests = "not_offered", 1
        return outcome
    outcome.requests += 1
    for _ in range(max_pages):
        path = page.path
        if any(f.action.endswith("/consent") for f in page.forms):
            page = browser.submit(page, page.form("/consent"), button=("decision", "consent"))
        elif path.endswith("/instructions"):
            page = browser.submit(page, page.form("/start"))
        elif (match := _PLAN_PATH.search(path)) is not None:
            page = _label_plan(browser, page, match.group(1), who, problems, outcome, dwell, sleep)
        elif path.endswith("/questionnaire"):
            page = _answer(browser, page, who, outcome)
        elif path.endswith("/done"):
            found = _CODE.search(page.text)
            outcome.stage, outcome.completion_code = "completed", found.group(1) if found else None
            return outcome
        elif path.endswith("/full"):
            outcome.stage = "no_places"
            return outcome
        else:
            raise PilotHTTPError(f"{page.url}: a page the simulated participant does not know")
        outcome.requests += 1
    raise PilotHTTPError(f"participant {pid}: still not done after {max_pages} pages (last {page.url})")


def _label_plan(browser: FormBrowser, page: Page, assignment: str, who: SimulatedParticipant,
                problems: Sequence[Problem], outcome: Outcome, dwell: tuple[float, float],
                sleep: Callable[[float], None]) -> Page:
    player = page.json("player-data")
    steps = [frame["action"] for frame in player["steps"]]
    problem = shown_problem(player, problems)
    labels = who.labels(problem, steps)
    form = page.form(f"/plans/{assignment}")
    token = {"csrf": form.hidden.get("csrf", ""), "plan": form.hidden.get("plan", "")}
    already = set(player.get("shown", []))
    for step, value in enumerate(labels, start=1):
        if step not in already:
            sleep(who.rng.uniform(*dwell))
            browser.post_json(page, player["urls"]["shown"], token | {"step": str(step)})
            outcome.requests += 1
        browser.post_json(page, player["urls"]["label"], token | {"step": str(step), "value": str(value)})
        outcome.requests += 1
    outcome.labels[token["plan"]] = labels
    return browser.submit(page, form, {f"label-{k}": str(v) for k, v in enumerate(labels, start=1)})


def shown_problem(player: dict[str, object], problems: Sequence[Problem]) -> Problem:
    """The study problem a plan page shows: the one with the page's goal whose initial state
    holds every fact the page starts from."""
    goal = set(player["goal"])  # type: ignore[arg-type]
    initial = set(player["initial"])  # type: ignore[arg-type]
    matches = [p for p in problems if {str(g) for g in p.goal} == goal and initial <= {str(a) for a in p.init}]
    if len(matches) != 1:
        key = str(player.get("plan", ""))
        named = [p for p in matches or problems if key.startswith(f"{p.name}.")]
        if len(named) == 1:
            return named[0]
        raise PilotHTTPError(f"plan {key!r}: the page's initial state and goal match "
                             f"{len(matches)} of the study's problems")
    return matches[0]


def _answer(browser: FormBrowser, page: Page, who: SimulatedParticipant, outcome: Outcome) -> Page:
    form = page.form("/questionnaire")
    fields = {}
    for name, values in form.choices.items():
        question = name.removeprefix("q-")
        fields[name] = outcome.answers[question] = who.answer(question, values)
    return browser.submit(page, form, fields)
