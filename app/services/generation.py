"""The generation job: per test problem, reconciliation search with the study's own inputs.

It reads everything from the study, never from hand-carried files: the robot model, mapping and
test problems of the latest study version, the approved model version, and the human-model
version that model was trained against (a model is only ever used with its own M_H). One task
per test problem, so several workers share a job; each task returns
`planner.generate.ProblemGeneration.as_json()`. The job's result lists, per problem, the pick
(the default one, which the admin can change with `set_pick`), the optimal plan and warnings.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db import run_write
from app.errors import NotFound
from app.jobs.context import TaskContext
from app.jobs.registry import JobKind, register
from app.models import Job
from app.services.human_source import resolve
from app.services.model_versions import approved_model, get_model, load_version
from app.services.study_package import load_stored
from planner.errors import PlannerError
from planner.generate import GenerateSettings, ProblemGeneration, generate_problem
from planner.generation_defaults import DEFAULT_MARGIN, DEFAULT_TIME_LIMIT, DEFAULT_TOLERANCE

KIND = "generate"


def parameters(session: Session, *, study: str, model_version: int | None = None, margin: int = DEFAULT_MARGIN,
               max_cost: int | None = None, tolerance: float | None = None, time_limit: float = DEFAULT_TIME_LIMIT,
               max_solutions: int = 10_000, fast_downward: bool = True) -> dict[str, Any]:
    """The job's parameters with every default made explicit (the approved model, its M_H, the
    study's tolerance), so the job row records exactly what produced its plans."""
    stored = load_stored(session, study)
    if model_version is None:
        approved = approved_model(session, study_id=stored.study_id)
        if approved is None:
            raise PlannerError(f"study '{study}' has no approved model version: retrain, then approve one")
        model_version = approved.number
    model = get_model(session, study_id=stored.study_id, number=model_version)
    if tolerance is None:
        tolerance = float(stored.settings.get("tolerance", DEFAULT_TOLERANCE))  # type: ignore[arg-type]
    GenerateSettings(margin=margin, max_cost=max_cost, tolerance=tolerance)  # checks the values
    return {"study": study, "model_version": model.number, "human_version": model.human_version,
            "margin": margin, "max_cost": max_cost, "tolerance": tolerance, "time_limit": time_limit,
            "max_solutions": max_solutions, "fast_downward": fast_downward}


def _split(session: Session, params: dict[str, Any]) -> list[str]:
    stored = load_stored(session, params["study"])
    tests = [p.name for p in stored.package.problems if p.split == "test"]
    if not tests:
        raise PlannerError(f"study '{params['study']}' has no test problems to generate plans for")
    return tests


def _run(ctx: TaskContext, params: dict[str, Any], key: str) -> dict[str, Any]:
    from planner.learning import check_human_model
    from planner.pddl import parse_domain

    ctx.progress(0.01, "loading the study and the model")
    with ctx.session_factory() as session:
        stored = load_stored(session, params["study"])
        loaded = load_version(session, study_id=stored.study_id, number=int(params["model_version"]))
        human = resolve(session, study_id=stored.study_id, base_text=stored.package.human_text,
                        number=params.get("human_version"), latest_if_none=False)
    check_human_model(loaded.metadata, human.text, warn=False)  # refuses a model of another M_H
    problem = stored.package.problem(key)
    settings = GenerateSettings(margin=int(params["margin"]), max_cost=params.get("max_cost"),
                                tolerance=float(params["tolerance"]), time_limit=params.get("time_limit"),
                                max_solutions=params.get("max_solutions"),
                                fast_downward=bool(params.get("fast_downward", True)))
    result = generate_problem(key, stored.package.robot, parse_domain(human.text, human.label),
                              stored.package.mapping, problem.problem, loaded.estimator,
                              robot_text=stored.package.robot_text, problem_text=problem.text, settings=settings,
                              progress=ctx.progress, interruptible=ctx.interruptible)
    for warning in result.warnings:
        ctx.log(f"warning: {warning}")
    out = result.as_json()
    if result.status == "cancelled":
        out["cancelled"] = True
    return out


def _conclude(_factory: Any, params: dict[str, Any], results: Mapping[str, dict[str, Any]],
              outcome: str) -> dict[str, Any]:
    problems = {}
    for key, data in results.items():
        gen = ProblemGeneration.from_json(data)
        problems[key] = {"status": gen.status, "max_cost": gen.max_cost, "optimal_cost": gen.optimal_cost,
                         "explicable_cost": gen.explicable_cost, "solutions": gen.solutions,
                         "pick": None if gen.pick is None else gen.pick.as_json(),
                         "optimal": None if gen.optimal is None else gen.optimal.as_json(),
                         "pick_is_optimal": gen.pick_is_optimal, "warnings": list(gen.warnings)}
    return {"outcome": outcome, "model_version": params["model_version"], "human_version": params["human_version"],
            "problems": problems, "warnings": [w for p in problems.values() for w in p["warnings"]]}


GENERATE = register(JobKind(KIND, "Generate explicable plans", _split, _run, _conclude))


def problem_results(session: Session, *, job_id: int) -> dict[str, ProblemGeneration]:
    """The full per-problem results (every candidate kept, the curve) of a generation job."""
    from app.models import JobTask

    rows = session.execute(select(JobTask.key, JobTask.result).where(JobTask.job_id == job_id)
                           .order_by(JobTask.position)).all()
    return {k: ProblemGeneration.from_json(r) for k, r in rows if r}


def set_pick(session: Session, *, job_id: int, problem: str, plan: list[str]) -> dict[str, Any]:
    """Change the pick of one problem to another candidate (or the optimal plan) of that job."""
    results = problem_results(session, job_id=job_id)
    gen = results.get(problem)
    if gen is None:
        raise NotFound(f"generation job {job_id} has no result for problem '{problem}'")
    choices = list(gen.candidates) + ([gen.optimal] if gen.optimal is not None else [])
    chosen = next((c for c in choices if list(c.plan) == list(plan)), None)
    if chosen is None:
        raise PlannerError(f"{problem}: that plan is not one of the job's candidates or its optimal plan")

    def work(s: Session) -> dict[str, Any]:
        job = s.get(Job, job_id)
        if job is None or job.kind != KIND or job.result is None:
            raise NotFound(f"no finished generation job {job_id}")
        result = dict(job.result)
        entry = dict(result["problems"][problem])
        entry["pick"] = chosen.as_json()
        entry["pick_is_optimal"] = gen.optimal is not None and chosen.plan == gen.optimal.plan
        entry["picked_by_hand"] = True
        result["problems"] = dict(result["problems"]) | {problem: entry}
        job.result = result
        return entry

    return run_write(session, work)
