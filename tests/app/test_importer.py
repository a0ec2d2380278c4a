"""Importing the shipped study packages: texts stored as loaded, plans validated with their
animation data exactly as `planner.validate` computes it, k slots per plan, idempotent re-import."""

from __future__ import annotations

from pathlib import Path

import pytest
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.config import Settings
from app.db import make_engine, make_session_factory, run_write
from app.models import Plan, PlanSlot, Problem, StudyVersion
from app.services.importer import import_package, load_package
from planner.grounding import ground
from planner.validate import validate

STUDIES = Path(__file__).resolve().parents[2] / "studies"


@pytest.mark.parametrize("slug", ["car", "delivery"])
def test_shipped_study_imports_exactly(settings: Settings, slug: str) -> None:
    package = load_package(STUDIES / slug)
    engine = make_engine(settings)
    with make_session_factory(engine)() as session:
        result = run_write(session, lambda s: import_package(s, package))
        assert (result.status, result.version) == ("created", 1)
        again = run_write(session, lambda s: import_package(s, package))
        assert again.status == "unchanged"
    with Session(engine) as s:
        version = s.scalar(select(StudyVersion))
        assert (version.robot_text, version.human_text, version.mapping_text, version.questionnaire_text) == (
            package.robot_text, package.human_text, package.mapping_text, package.questionnaire_text)
        assert version.consent == package.consent and version.instructions == package.instructions
        assert [q["id"] for q in version.questionnaire] == [q.id for q in package.questionnaire]
        assert version.settings["renderer"] == package.settings.renderer
        assert s.scalar(select(func.count()).select_from(Problem)) == len(package.problems)
        plans = {p.key: p for p in s.scalars(select(Plan))}
        assert set(plans) == {p.id for p in package.plans}
        problems = {p.name: p for p in package.problems}
        for candidate in package.plans:
            plan = plans[candidate.id]
            assert plan.phase == problems[candidate.problem].split
            assert plan.steps == list(candidate.steps)
            task = ground(package.robot, problems[candidate.problem].problem)
            check = validate(task, candidate.steps)
            assert check.valid and plan.cost == check.cost
            anim = plan.animation
            assert set(anim["initial"]) == set(task.atom_names(task.init))
            state = set(anim["initial"])
            for k, frame in enumerate(anim["steps"], start=1):
                assert frame["action"] == candidate.steps[k - 1]
                state = (state - set(frame["deleted"])) | set(frame["added"])
                assert state == set(task.atom_names(check.states[k]))
            slots = s.scalar(select(func.count()).select_from(PlanSlot).where(PlanSlot.plan_id == plan.id))
            assert slots == package.settings.participants_per_plan
    engine.dispose()
