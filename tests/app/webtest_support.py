"""Helpers for the web platform's tests: a tiny study, temporary databases, and a participant
driver that walks the flow through plain form posts (as a program would). The fixtures built on
them are in conftest.py; tests/browser imports this module too.

The tiny study is the courier domain under tests/fixtures/tiny-study, built into an object
with the attributes of `planner.study.Study` (the API documented in STUDY_API.md), so the
assignment and flow tests control k, n and the number of plans exactly.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from fastapi.testclient import TestClient

from app.config import Settings
from app.db import make_engine, make_session_factory, run_write
from app.services.importer import import_package
from planner.pddl import parse_domain, parse_problem
from planner.study import StudySettings

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
TINY = FIXTURES / "tiny-study"
PG_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"


# --- a tiny study package, shaped like planner.study.Study ------------------------------------


@dataclass(frozen=True)
class TinyOption:
    value: str
    label: str
    edits: tuple[Any, ...] = ()


@dataclass(frozen=True)
class TinyQuestion:
    id: str
    text: str
    kind: str
    options: tuple[TinyOption, ...]


@dataclass(frozen=True)
class TinyProblem:
    name: str
    split: str
    path: Path
    text: str
    problem: Any


@dataclass(frozen=True)
class TinyPlan:
    id: str
    problem: str
    steps: tuple[str, ...]
    path: Path
    text: str


@dataclass(frozen=True)
class TinyStudy:
    slug: str
    name: str
    description: str
    instructions: str
    consent: str
    threshold: float
    settings: StudySettings
    root: Path
    robot_text: str
    human_text: str
    robot: Any
    human: Any
    mapping: Any
    mapping_text: str
    problems: tuple[TinyProblem, ...]
    questionnaire: tuple[TinyQuestion, ...]
    questionnaire_text: str
    plans: tuple[TinyPlan, ...] = field(default=())
    phase_texts: dict[str, dict[str, str]] = field(default_factory=dict)
    wording: dict[str, str] = field(default_factory=dict)
    wording_text: str = ""


BASE_PLAN = ("pick box depot", "move depot yard", "move yard dock", "drop box dock")


def tiny_plans(count: int, problem: str = "deliver-1") -> tuple[TinyPlan, ...]:
    """`count` distinct valid plans: the direct delivery after i depot-yard round trips."""
    plans = []
    for i in range(count):
        steps = ("move depot yard", "move yard depot") * i + BASE_PLAN
        text = "".join(f"({s})\n" for s in steps)
        plans.append(TinyPlan(f"{problem}.detour-{i}", problem, steps, TINY / "plans" / f"{problem}.detour-{i}.plan", text))
    return tuple(plans)


def tiny_study(*, slug: str = "tiny", plans: int = 6, test_plans: int = 0, k: int = 2, n: int = 3,
               questionnaire: bool = True, lease_minutes: int = 30, renderer: str = "generic",
               test_settings: dict[str, int] | None = None, phase_texts: dict[str, dict[str, str]] | None = None,
               description: str = "A robot carries a box to the dock.") -> TinyStudy:
    """The tiny study: `plans` training plans and `test_plans` test plans, k participants per
    plan and n plans per participant; `test_settings` is its [settings.test] table and
    `phase_texts` its [train]/[test] texts, as study.toml would give them."""
    robot_text = (TINY / "robot.pddl").read_text()
    robot = parse_domain(robot_text, str(TINY / "robot.pddl"))
    problem_path = TINY / "problems" / "deliver-1.pddl"
    problem_text = problem_path.read_text()
    problems = [TinyProblem("deliver-1", "train", problem_path, problem_text,
                            parse_problem(problem_text, str(problem_path), robot))]
    all_plans = tiny_plans(plans)
    if test_plans:
        text2 = problem_text.replace("deliver-1", "deliver-2")
        problems.append(TinyProblem("deliver-2", "test", problem_path, text2, parse_problem(text2, "deliver-2", robot)))
        all_plans += tiny_plans(test_plans, "deliver-2")
    questions = (
        TinyQuestion("q1", "Should the robot take the shortest road?", "yes_no",
                     (TinyOption("yes", "Yes"), TinyOption("no", "No"))),
        TinyQuestion("q2", "Which do you expect first?", "choice",
                     (TinyOption("pick", "Picking up"), TinyOption("move", "Moving"))),
    ) if questionnaire else ()
    return TinyStudy(
        slug=slug, name="Tiny courier study", description=description,
        instructions="Watch each plan.\n\nLabel every action.", consent="You agree to take part.\n- Anonymous\n- Voluntary",
        threshold=0.7, settings=StudySettings(
            plans_per_participant=n, participants_per_plan=k, lease_minutes=lease_minutes,
            completion_code="TINY-DONE", redirect_url="https://example.org/complete?cc={code}", renderer=renderer,
            phases={"test": dict(test_settings)} if test_settings else {}),
        root=TINY, robot_text=robot_text, human_text=robot_text, robot=robot, human=robot, mapping=None,
        mapping_text="[actions]\n", problems=tuple(problems), questionnaire=questions,
        questionnaire_text="# tiny\n", plans=all_plans, phase_texts=phase_texts or {},
    )


# --- databases --------------------------------------------------------------------------------


def sqlite_settings(tmp_path: Path, **overrides: Any) -> Settings:
    return Settings(environment="test", database_url=f"sqlite:///{tmp_path / 'explicable.db'}",
                    secret_key="test-secret-" + "x" * 40, **overrides)


def postgres_available() -> bool:
    try:
        import psycopg

        with psycopg.connect("host=127.0.0.1 port=5432 user=postgres dbname=test", connect_timeout=3):
            return True
    except Exception:
        return False


def import_into(settings: Settings, package: TinyStudy) -> None:
    engine = make_engine(settings)
    try:
        with make_session_factory(engine)() as session:
            run_write(session, lambda s: import_package(s, package))  # type: ignore[arg-type]
    finally:
        engine.dispose()


# --- a participant who drives the forms -------------------------------------------------------

CSRF = re.compile(r'name="csrf" value="([^"]+)"')
PLAN_KEY = re.compile(r'name="plan" value="([^"]+)"')


def csrf_of(html: str) -> str:
    match = CSRF.search(html)
    assert match, "page has no form token"
    return match.group(1)


def without_form_token(html: str) -> str:
    """A page without its form token, which carries the second it was made in: two renderings of
    the same page compare equal even when a second ticks between them."""
    return CSRF.sub("", html)


def plan_form(html: str) -> tuple[str, str]:
    """A plan page's form token and plan key: the two fields every form on the page posts."""
    key = PLAN_KEY.search(html)
    assert key, "page has no plan key"
    return csrf_of(html), key.group(1)


class OnPlan(NamedTuple):
    """A participant on a plan page: who, the page, and the page's form token and plan key."""

    walker: Walker
    page: Any
    token: str
    key: str


class Walker:
    """Walks one participant through a study with plain form posts, like a program would."""

    def __init__(self, client: TestClient, slug: str = "tiny", pid: str | None = None) -> None:
        self.client = client
        self.slug = slug
        self.pid = pid

    def open_link(self) -> Any:
        params = {"PROLIFIC_PID": self.pid, "STUDY_ID": "study-1", "SESSION_ID": "session-1"} if self.pid else {}
        return self.client.get(f"/s/{self.slug}", params=params)

    def consent(self) -> Any:
        page = self.open_link()
        assert page.status_code == 200, page.text
        data = {"csrf": csrf_of(page.text), "decision": "consent"}
        if self.pid:
            data |= {"PROLIFIC_PID": self.pid, "STUDY_ID": "study-1", "SESSION_ID": "session-1"}
        return self.client.post(f"/s/{self.slug}/consent", data=data)

    def start(self) -> Any:
        page = self.client.get(f"/s/{self.slug}/instructions")
        assert page.status_code == 200, page.text
        return self.client.post(f"/s/{self.slug}/start", data={"csrf": csrf_of(page.text)})

    def first_plan(self) -> Any:
        """Consent and start: the page of the first plan."""
        self.follow(self.consent())
        return self.follow(self.start())

    def follow(self, response: Any) -> Any:
        while response.status_code in (302, 303):
            response = self.client.get(response.headers["location"])
        return response

    def current(self) -> Any:
        return self.follow(self.open_link())

    def plan_url(self, page: Any) -> str:
        return str(page.url.path)

    def show_all(self, page: Any, steps: int) -> None:
        token, key = plan_form(page.text)
        for step in range(1, steps + 1):
            r = self.client.post(f"{self.plan_url(page)}/shown", data={"csrf": token, "plan": key, "step": step},
                                 headers={"Accept": "application/json"})
            assert r.status_code == 200, r.text

    def label_and_submit(self, page: Any, value: int = 1) -> Any:
        steps = len(re.findall(r'class="step[ "]', page.text))
        self.show_all(page, steps)
        token, key = plan_form(page.text)
        data = {"csrf": token, "plan": key} | {f"label-{k}": str(value) for k in range(1, steps + 1)}
        return self.client.post(self.plan_url(page), data=data)

    def label_every_plan(self, page: Any) -> Any:
        """From the plan `page` on, label and submit each plan; the first page after the plans."""
        while "/plans/" in str(page.url):
            page = self.follow(self.label_and_submit(page))
        return page

    def answer(self, page: Any) -> Any:
        names = sorted(set(re.findall(r'name="(q-[^"]+)" value="([^"]+)"', page.text)))
        data: dict[str, str] = {"csrf": csrf_of(page.text)}
        for name, value in names:
            data.setdefault(name, value)
        return self.client.post(f"/s/{self.slug}/questionnaire", data=data)

    def complete(self) -> Any:
        """Consent, start, label every plan, answer the questionnaire; the completion page."""
        page = self.label_every_plan(self.first_plan())
        if str(page.url).endswith("/questionnaire"):
            page = self.follow(self.answer(page))
        return page
