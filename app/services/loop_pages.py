"""The console's loop pages as typed views: retrain, approve a model, generate, pick, publish,
the jobs with their progress, and the test phase's results.

The work itself is done by the job kinds (`app.services.retraining`, `app.services.generation`)
and by `app.services.publish` / `app.services.results`; this module reads what a page shows and
starts what a form asks, so that the routes stay routes. Every function takes the request's one
session first (`await db.run(fn, ...)`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.config import Settings
from app.errors import InvalidInput, NotFound
from app.models import Publication
from app.services import generation, human_models, pilot_jobs, retraining
from app.services.figures import curve_figure, predicted_observed_figure
from app.services.jobs import JobView, get_job, list_jobs, start_job
from app.services.model_versions import ModelVersionView, approve_model, approved_model, list_models
from app.services.publish import test_phase_assignments
from app.services.results import FIGURES as RESULT_FIGURES
from app.services.results import ResultsReport, study_results
from app.services.results import results_figure as draw_result_figure
from app.services.study_package import latest_version
from planner.generate import ProblemGeneration, ScoredPlan
from planner.generation_defaults import DEFAULT_MARGIN, DEFAULT_TIME_LIMIT, DEFAULT_TOLERANCE
from planner.learning import ALGORITHMS

JOB_FIGURES = {"retrain": ("predicted.svg",), "generate": ("curve.svg",), "pilot": ("power.svg",)}


@dataclass(frozen=True)
class PublicationSummary:
    id: int
    job_id: int
    model_version: int
    human_version: int | None
    problems: int
    plans: int
    published_by: str | None


@dataclass(frozen=True)
class LoopPage:
    """/admin/studies/{slug}/loop: the forms of each step and what each step made so far."""

    slug: str
    name: str
    phase: str
    human_versions: tuple[int, ...]
    algorithms: tuple[str, ...]
    models: tuple[ModelVersionView, ...]
    approved_model: int | None
    jobs: tuple[JobView, ...]
    generations: tuple[JobView, ...]      # succeeded generation jobs, newest first (publishable)
    publication: PublicationSummary | None
    test_assignments: int                 # the published test phase's plans handed out so far
    margin: int
    tolerance: float
    time_limit: float

    @property
    def running(self) -> bool:
        return any(not j.finished for j in self.jobs)


def _summary(row: Publication) -> PublicationSummary:
    plans = {key for roles in row.plans.values() for key in roles.values()}
    return PublicationSummary(row.id, row.job_id, row.model_version, row.human_version, len(row.plans), len(plans),
                              row.published_by)


def loop_page(session: Session, *, slug: str) -> LoopPage:
    study, version = latest_version(session, slug)
    publication = session.scalar(select(Publication).where(Publication.study_id == study.id,
                                                           Publication.study_version_id == version.id)
                                 .order_by(Publication.id.desc()).limit(1))
    taken = test_phase_assignments(session, version_id=version.id)
    jobs = list_jobs(session, study_id=study.id, limit=20)
    approved = approved_model(session, study_id=study.id)
    settings = dict(version.settings or {})
    return LoopPage(
        slug=slug, name=version.name, phase=study.current_phase,
        human_versions=tuple(v.number for v in human_models.list_versions(session, slug=slug)),
        algorithms=ALGORITHMS, models=tuple(list_models(session, study_id=study.id)),
        approved_model=None if approved is None else approved.number, jobs=tuple(jobs),
        generations=tuple(j for j in jobs if j.kind == generation.KIND and j.status == "succeeded"),
        publication=None if publication is None else _summary(publication), test_assignments=taken,
        margin=DEFAULT_MARGIN, tolerance=float(settings.get("tolerance", DEFAULT_TOLERANCE)),
        time_limit=DEFAULT_TIME_LIMIT)


def study_jobs(session: Session, *, slug: str) -> tuple[JobView, ...]:
    """The study's newest jobs (the loop page's polled block)."""
    study, _ = latest_version(session, slug)
    return tuple(list_jobs(session, study_id=study.id, limit=20))


# --- starting work ------------------------------------------------------------------------------


def start_retrain(session: Session, *, settings: Settings, slug: str, algorithm: str | None, phase: str,
                  human_version: int | None, started_by: str) -> JobView:
    params = retraining.parameters(study=slug, phase=phase, human_version=human_version, algorithm=algorithm)
    return start_job(session, settings, kind=retraining.KIND, parameters=params, started_by=started_by)


def start_pilot(session: Session, *, settings: Settings, slug: str, sweep: list[int] | None,
                algorithm: str | None, started_by: str, options: dict[str, Any]) -> JobView:
    """A pilot job; `options` holds the form's participants, test_participants, noise, seed,
    search_seconds and seeds that were given (the others keep `pilot_jobs.parameters`' defaults)."""
    latest_version(session, slug)  # a missing study is a 404 before any job row
    params = pilot_jobs.parameters(study=slug, sweep=sweep, algorithm=algorithm, **options)
    return start_job(session, settings, kind=pilot_jobs.KIND, parameters=params, started_by=started_by)


def start_generation(session: Session, *, settings: Settings, slug: str, margin: int | None, max_cost: int | None,
                     tolerance: float | None, time_limit: float | None, started_by: str) -> JobView:
    """A generation job; a field left empty keeps `generation.parameters`' default."""
    given = {"margin": margin, "time_limit": time_limit}
    params = generation.parameters(session, study=slug, max_cost=max_cost, tolerance=tolerance,
                                   **{k: v for k, v in given.items() if v is not None})
    return start_job(session, settings, kind=generation.KIND, parameters=params, started_by=started_by)


def approve(session: Session, *, slug: str, number: int, approved_by: str) -> ModelVersionView:
    study, _ = latest_version(session, slug)
    return approve_model(session, study_id=study.id, number=number, approved_by=approved_by)


# --- one job --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CandidateRow:
    """One plan of a generation as its table row; `choice` is what the pick form posts."""

    choice: str
    solution: int | None
    cost: int
    score: float
    action: float
    causal_link: float
    state_sequence: float
    closest_expected: str
    plan: tuple[str, ...]
    is_pick: bool
    is_optimal: bool


@dataclass(frozen=True)
class ProblemRows:
    problem: str
    status: str
    max_cost: int
    optimal_cost: int | None
    explicable_cost: int | None
    solutions: int
    nodes: int
    seconds: float
    warnings: tuple[str, ...]
    pick: CandidateRow | None
    optimal: CandidateRow | None
    candidates: tuple[CandidateRow, ...]
    picked_by_hand: bool

    @property
    def pick_is_optimal(self) -> bool:
        return self.pick is not None and self.pick.is_optimal


@dataclass(frozen=True)
class ScoreRow:
    algorithm: str
    fit_r2: float
    heldout_r2: float
    chosen: bool


@dataclass(frozen=True)
class RetrainView:
    model_version: int | None
    approved: bool
    chosen: str | None
    samples: int
    problems: int
    folds: int | None
    human_version: int | None
    phase: str
    scores: tuple[ScoreRow, ...]
    per_problem: tuple[tuple[str, int], ...]
    skipped_problems: tuple[str, ...] = ()   # labelled, but M_H has no plan for them


@dataclass(frozen=True)
class PilotRun:
    """One pilot run of a pilot job, as its row in the job page's table."""

    key: str
    participants: int
    seed: int
    questions_recovered: int
    questions_decided: int
    missed: tuple[str, ...]
    wrongly_added: tuple[str, ...]
    heldout_r2: float | None
    score_gap: float | None
    p_value: float | None
    seconds: float
    stopped: str | None = None          # where the study's loop stopped, and why (no report then)


@dataclass(frozen=True)
class JobPage:
    job: JobView
    slug: str | None
    retrain: RetrainView | None
    problems: tuple[ProblemRows, ...]     # generation: every problem with a result so far
    pilot: tuple[PilotRun, ...]           # pilot: every finished run
    figures: tuple[str, ...]
    publishable: bool
    published: bool


def _row(choice: str, plan: ScoredPlan, *, pick: ScoredPlan | None, optimal: ScoredPlan | None) -> CandidateRow:
    return CandidateRow(choice, plan.solution, plan.cost, plan.score, plan.action, plan.causal_link,
                        plan.state_sequence, " ".join(f"({s})" for s in plan.closest_expected), plan.plan,
                        pick is not None and plan.plan == pick.plan, optimal is not None and plan.plan == optimal.plan)


def _problem_rows(gen: ProblemGeneration, entry: dict[str, Any] | None) -> ProblemRows:
    """A problem's rows; the pick is the job result's (the admin may have changed it), else the task's."""
    pick = ScoredPlan.from_json(entry["pick"]) if entry and entry.get("pick") else gen.pick
    rows = tuple(_row(f"c{i}", c, pick=pick, optimal=gen.optimal) for i, c in enumerate(gen.candidates))
    optimal = None if gen.optimal is None else _row("optimal", gen.optimal, pick=pick, optimal=gen.optimal)
    chosen = next((r for r in (*rows, *([optimal] if optimal else [])) if r.is_pick), None)
    return ProblemRows(gen.problem, gen.status, gen.max_cost, gen.optimal_cost, gen.explicable_cost, gen.solutions,
                       gen.nodes, gen.seconds, gen.warnings, chosen, optimal, rows,
                       bool(entry and entry.get("picked_by_hand")))


def _retrain_view(session: Session, job: JobView) -> RetrainView | None:
    r = job.result or {}
    if "scores" not in r:
        return None
    number = r.get("model_version")
    approved = False
    if number is not None and job.study_id is not None:
        current = approved_model(session, study_id=job.study_id)
        approved = current is not None and current.number == number
    return RetrainView(number, approved, r.get("chosen"), int(r.get("samples", 0)), int(r.get("problems", 0)),
                       r.get("folds"), r.get("human_version"), str(r.get("phase", "train")),
                       tuple(ScoreRow(s["algorithm"], float(s["fit_r2"]), float(s["heldout_r2"]),
                                      s["algorithm"] == r.get("chosen")) for s in r["scores"]),
                       tuple(sorted((str(k), int(v)) for k, v in r.get("per_problem", {}).items())),
                       tuple(r.get("skipped_problems", ())))


def job_page(session: Session, *, job_id: int) -> JobPage:
    job = get_job(session, job_id=job_id)
    slug = job.parameters.get("study") if isinstance(job.parameters.get("study"), str) else None
    retrain = _retrain_view(session, job) if job.kind == retraining.KIND else None
    problems: tuple[ProblemRows, ...] = ()
    published = False
    if job.kind == generation.KIND:
        entries = (job.result or {}).get("problems", {})
        problems = tuple(_problem_rows(gen, entries.get(name))
                         for name, gen in generation.problem_results(session, job_id=job_id).items())
        published = session.scalar(select(Publication.id).where(Publication.job_id == job_id).limit(1)) is not None
    pilot = tuple(_pilot_run(r) for r in pilot_jobs.report_rows(session, job_id=job_id)) \
        if job.kind == pilot_jobs.KIND else ()
    figures = tuple(name for name in JOB_FIGURES.get(job.kind, ())
                    if (retrain is not None and retrain.samples) or problems
                    or sum(r.stopped is None for r in pilot) > 1)
    return JobPage(job, slug, retrain, problems, pilot, figures,
                   publishable=job.kind == generation.KIND and job.status == "succeeded", published=published)


def _pilot_run(row: dict[str, Any]) -> PilotRun:
    from app.pilot.sweep import summarise

    if "report" not in row:
        return PilotRun(row["key"], int(row["participants"]), int(row["seed"]), 0, 0, (), (), None, None, None, 0.0,
                        stopped=f"{row['stage']}: {row['error']}")
    report = row["report"]
    return PilotRun(row["key"], int(row["participants"]), int(row["seed"]), int(report["questions_recovered"]),
                    int(report["questions_decided"]), tuple(report["edits"]["missed"]),
                    tuple(report["edits"]["wrongly_added"]), report.get("heldout_r2"),
                    summarise(report)["score_gap"], (report.get("wilcoxon") or {}).get("p_value"),
                    float(report["seconds"]["total"]))


def job_figure(session: Session, *, job_id: int, name: str) -> str:
    """A job's figure as SVG: the retrained model's predicted against observed scores, or the
    generation's score-by-solution-number curve (the paper's Figure 5)."""
    job = get_job(session, job_id=job_id)
    if name not in JOB_FIGURES.get(job.kind, ()):
        raise NotFound(f"job {job_id} has no figure {name}")
    if job.kind == retraining.KIND:
        points = (job.result or {}).get("points")
        if not points:
            raise NotFound(f"job {job_id} has no trained model to plot yet")
        return predicted_observed_figure(points)
    if job.kind == pilot_jobs.KIND:
        from app.pilot.sweep import power_curve, summarise

        rows = [{"participants": r["participants"], **summarise(r["report"])}
                for r in pilot_jobs.report_rows(session, job_id=job_id) if "report" in r]
        if len(rows) < 2:
            raise NotFound(f"job {job_id} has fewer than two pilot runs to draw a curve through")
        return power_curve(rows)
    curves = {k: [list(p) for p in g.curve] for k, g in generation.problem_results(session, job_id=job_id).items()}
    if not curves:
        raise NotFound(f"job {job_id} has found no plans yet")
    return curve_figure(curves)


def change_pick(session: Session, *, job_id: int, problem: str, choice: str) -> str:
    """Make candidate `choice` ("c<i>" or "optimal") the problem's pick; returns the study slug."""
    results = generation.problem_results(session, job_id=job_id)
    gen = results.get(problem)
    if gen is None:
        raise NotFound(f"generation job {job_id} has no result for problem '{problem}'")
    if choice == "optimal" and gen.optimal is not None:
        plan = gen.optimal.plan
    elif choice.startswith("c") and choice[1:].isdigit() and int(choice[1:]) < len(gen.candidates):
        plan = gen.candidates[int(choice[1:])].plan
    else:
        raise InvalidInput(f"{problem}: there is no candidate '{choice}' in generation job {job_id}")
    generation.set_pick(session, job_id=job_id, problem=problem, plan=list(plan))
    return str(get_job(session, job_id=job_id).parameters["study"])


# --- results ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ResultsPage:
    slug: str
    name: str
    report: ResultsReport | None          # None: nothing published yet
    data: dict[str, Any] | None           # `report.as_json()`, what results.json holds


def results_page(session: Session, *, slug: str) -> ResultsPage:
    _, version = latest_version(session, slug)
    try:
        report = study_results(session, slug=slug, with_figures=False)
    except NotFound:
        return ResultsPage(slug, version.name, None, None)
    return ResultsPage(slug, version.name, report, report.as_json())


def results_figure(session: Session, *, slug: str, name: str) -> str:
    if name not in RESULT_FIGURES:
        raise NotFound(f"the results have no figure {name}")
    return draw_result_figure(session, slug=slug, name=name)
