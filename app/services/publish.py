"""Publish a generation job's picks as the study's test phase.

Per test problem the picked explicable plan and the optimal plan become test-phase plans of the
study's latest version (one plan when they are the same), each validated in M_R and given the
test phase's participants-per-plan slots. Participants see them blind, in their own seeded
order, on the same labelling page and without the questionnaire (the participant flow does
that for every test-phase plan). The `Publication` row records the job, the model version and
the human-model version that produced them. A test phase that already has participants is
never replaced: its labels would lose the plans they belong to.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from app.db import run_write
from app.errors import AppError, NotFound
from app.models import MAX_ID, Assignment, Job, Plan, PlanSlot, Problem, Publication, Study
from app.services.animation import plan_animation
from app.services.study_package import load_stored
from planner.study import phase_settings


class PublishError(AppError):
    status_code = 409
    title = "Test phase not published"


@dataclass(frozen=True)
class PublicationView:
    id: int
    slug: str
    job_id: int
    model_version: int
    human_version: int | None
    plans: dict[str, dict[str, str]]
    plan_count: int
    same_plan: int
    phase_switched: bool

    def as_json(self) -> dict[str, Any]:
        return {"publication": self.id, "study": self.slug, "job": self.job_id, "model_version": self.model_version,
                "human_version": self.human_version, "plans": self.plans, "plan_count": self.plan_count,
                "same_plan": self.same_plan, "phase": "test" if self.phase_switched else None}


def test_phase_assignments(session: Session, *, version_id: int) -> int:
    """How many of the version's test-phase plans participants were handed: once any were, the
    test phase is theirs and is never replaced."""
    return session.scalar(select(func.count()).select_from(Assignment).join(Plan, Plan.id == Assignment.plan_id)
                          .where(Plan.study_version_id == version_id, Plan.phase == "test")) or 0


def latest_generation(session: Session, *, study_id: int) -> int:
    job_id = session.scalar(select(Job.id).where(Job.study_id == study_id, Job.kind == "generate",
                                                 Job.status == "succeeded").order_by(Job.id.desc()).limit(1))
    if job_id is None:
        raise NotFound("the study has no succeeded generation job to publish: generate first")
    return job_id


def publish(session: Session, *, slug: str, job_id: int | None = None, published_by: str | None = None,
            switch_phase: bool = True) -> PublicationView:
    """Make the test phase from generation job `job_id` (default: the study's latest succeeded one)."""
    stored = load_stored(session, slug)
    if job_id is None:
        job_id = latest_generation(session, study_id=stored.study_id)
    job = session.get(Job, job_id) if 1 <= job_id <= MAX_ID else None
    if job is None or job.kind != "generate" or job.parameters.get("study") != slug:
        raise NotFound(f"no generation job {job_id} of study '{slug}'")
    if job.status != "succeeded" or not job.result:
        raise PublishError(f"generation job {job_id} is {job.status}: only a succeeded job's picks are published")
    problems: dict[str, Any] = job.result["problems"]
    tests = {p.name: p for p in stored.package.problems if p.split == "test"}
    missing = sorted(set(tests) - set(problems))
    if missing:
        raise PublishError(f"generation job {job_id} has no plans for {', '.join(missing)}")
    slots = phase_settings(stored.settings, "test").participants_per_plan
    prepared = []
    for name in sorted(tests):
        entry = problems[name]
        if entry.get("pick") is None or entry.get("optimal") is None:
            raise PublishError(f"{name}: generation found no plan or no optimal plan to publish")
        pick, optimal = list(entry["pick"]["plan"]), list(entry["optimal"]["plan"])
        roles = [("explicable", pick), ("optimal", optimal)] if pick != optimal else [("explicable-optimal", pick)]
        for role, steps in roles:
            animation, cost = plan_animation(stored.package.robot, tests[name].problem, steps,
                                             source=f"generation job {job_id}, {name} ({role})")
            prepared.append((name, role, steps, cost, animation))

    def work(s: Session) -> Publication:
        taken = test_phase_assignments(s, version_id=stored.version_id)
        if taken:
            raise PublishError(f"the test phase of '{slug}' already has {taken} assignment(s): publishing again "
                               "would orphan their labels; import a new study version instead")
        old = select(Plan.id).where(Plan.study_version_id == stored.version_id, Plan.phase == "test")
        s.execute(delete(PlanSlot).where(PlanSlot.plan_id.in_(old)))
        s.execute(delete(Plan).where(Plan.study_version_id == stored.version_id, Plan.phase == "test"))
        problem_ids = dict(s.execute(select(Problem.name, Problem.id).where(
            Problem.study_version_id == stored.version_id)).all())
        keys: dict[str, dict[str, str]] = {}
        for name, role, steps, cost, animation in prepared:
            key = f"{name}.test-{role}"
            text = "".join(f"({step})\n" for step in steps) + f"; cost = {cost} (generation job {job_id})\n"
            plan = Plan(study_version_id=stored.version_id, problem_id=problem_ids[name], key=key, phase="test",
                        steps=steps, cost=cost, text=text, animation=animation)
            s.add(plan)
            s.flush()
            s.add_all(PlanSlot(plan_id=plan.id, slot_no=n) for n in range(1, slots + 1))
            for r in role.split("-"):
                keys.setdefault(name, {})[r] = key
        row = Publication(study_id=stored.study_id, study_version_id=stored.version_id, job_id=job_id,
                          model_version=int(job.parameters["model_version"]),
                          human_version=job.parameters.get("human_version"), plans=keys, published_by=published_by)
        s.add(row)
        if switch_phase:
            study = s.get(Study, stored.study_id)
            assert study is not None
            study.current_phase = "test"
        s.flush()
        return row

    row = run_write(session, work)
    return PublicationView(row.id, slug, job_id, row.model_version, row.human_version, dict(row.plans),
                           len(prepared), sum(1 for _, role, *_ in prepared if role == "explicable-optimal"),
                           switch_phase)


def latest_publication(session: Session, *, study_id: int, version_id: int) -> Publication:
    row = session.scalar(select(Publication).where(Publication.study_id == study_id,
                                                   Publication.study_version_id == version_id)
                         .order_by(Publication.id.desc()).limit(1))
    if row is None:
        raise NotFound("the study's current version has no published test phase: publish a generation first")
    return row
