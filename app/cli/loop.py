"""`explicable worker` and the loop's study commands: `study retrain|generate|publish|results`.

The study commands run the same job code the dashboard's jobs run, in the foreground: the job
is recorded in the database (it shows on the dashboard like any other), its tasks run in this
process with a terminal progress bar, and Ctrl-C cancels it, keeping what was found so far.
`explicable worker` serves the PostgreSQL queue (procrastinate); on SQLite `explicable serve`
starts its own worker process. Web and planner modules are imported inside the commands.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from app.cli import cli
from app.cli.database import database_engine, load_settings
from app.cli.errors import fail, one_line, print_json
from app.cli.options import JsonOption
from app.cli.study import study_app
from planner.generation_defaults import DEFAULT_MARGIN, DEFAULT_TIME_LIMIT, DEFAULT_TOLERANCE

if TYPE_CHECKING:
    from app.config import Settings



def _settings() -> Settings:
    return load_settings()


@cli.command("worker")
def worker_command(
    concurrency: Annotated[int, typer.Option(min=1, help="Tasks run at once by this process.")] = 1,
    json_output: JsonOption = False,
) -> None:
    """Run a job worker on DATABASE_URL's PostgreSQL queue until Ctrl-C or SIGTERM.

    Start one per core on as many machines as the lab has; each takes one task at a time (one
    test problem of a generation job, one retraining). Tasks a dead worker left running are
    marked failed when a worker starts.
    """
    from app.jobs.queue import run_worker
    from app.jobs.runner import worker_name

    settings = _settings()
    if settings.is_sqlite:
        fail("explicable worker serves the PostgreSQL queue; on SQLite `explicable serve` runs its own "
             "worker process (set DATABASE_URL to a postgresql+psycopg:// URL)")

    def ready() -> None:
        if json_output:
            print_json({"worker": worker_name(), "queue": "explicable", "concurrency": concurrency})
        else:
            typer.echo(f"worker {worker_name()} waiting for jobs (concurrency {concurrency})")
        sys.stdout.flush()

    try:
        run_worker(settings.database_url, concurrency=concurrency, on_ready=ready)
    except Exception as exc:  # an unreachable database: one line, never a traceback
        fail(f"worker: {one_line(str(exc))}")


# ---------------------------------------------------------------------------------- study loop

EXIT_FAILED, EXIT_CANCELLED = 1, 130


@contextmanager
def _database() -> Iterator[tuple[Settings, Any]]:
    """Settings and a session factory on DATABASE_URL (disposed after; database errors are one line)."""
    from app.db import make_session_factory

    settings = _settings()
    with database_engine(settings) as engine:
        yield settings, make_session_factory(engine)


@contextmanager
def _reported() -> Iterator[None]:
    """Bad input of any layer as one line and exit status 2 (never a traceback)."""
    from sqlalchemy.exc import SQLAlchemyError

    from app.errors import AppError
    from planner.errors import PlannerError

    try:
        yield
    except (AppError, PlannerError, LookupError) as exc:
        fail(str(getattr(exc, "message", None) or exc))
    except SQLAlchemyError as exc:
        fail(f"database: {one_line(str(getattr(exc, 'orig', None) or exc))} (did you run `explicable db upgrade`?)")


def _run_job(settings: Settings, factory: Any, kind: str, parameters: dict[str, Any], quiet: bool) -> Any:
    """Record a job and run it here with a progress bar on stderr; Ctrl-C cancels it."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from app.jobs.runner import request_cancel, run_foreground
    from app.services.jobs import get_job, start_job

    with factory() as session:
        job = start_job(session, settings, kind=kind, parameters=parameters, backend="foreground",
                        started_by=f"cli:{os.environ.get('USER', 'unknown')}")
    interrupted = threading.Event()

    def on_interrupt(_signum: int, _frame: Any) -> None:
        if not interrupted.is_set():
            interrupted.set()
            threading.Thread(target=request_cancel, args=(factory, job.id), daemon=True).start()

    previous = signal.signal(signal.SIGINT, on_interrupt)
    progress = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                        TimeElapsedColumn(), TextColumn("{task.fields[detail]}"),
                        console=Console(stderr=True), disable=quiet, transient=False)
    try:
        with progress:
            bar = progress.add_task(f"job {job.id} {kind}", total=1.0, detail="")
            state = {"index": 0, "count": max(1, len(job.tasks)), "key": ""}

            def on_task(index: int, count: int, key: str) -> None:
                state.update(index=index, count=count, key=key)
                progress.update(bar, completed=index / count, detail=key)

            def on_progress(fraction: float, text: str) -> None:
                done = (state["index"] + fraction) / state["count"]  # type: ignore[operator]
                progress.update(bar, completed=done, detail=f"{state['key']}: {text}"[:70])

            status = run_foreground(factory, job.id, on_task=on_task, on_progress=on_progress)
            progress.update(bar, completed=1.0 if status == "succeeded" else None, detail=status)
    finally:
        signal.signal(signal.SIGINT, previous)
    with factory() as session:
        return get_job(session, job_id=job.id)


def _finish(view: Any) -> None:
    if view.status == "failed":
        typer.echo(one_line(f"job {view.id} failed: {view.error}"), err=True)
        raise typer.Exit(EXIT_FAILED)
    if view.status == "cancelled":
        typer.echo(f"job {view.id} cancelled; what was found so far is kept in its result", err=True)
        raise typer.Exit(EXIT_CANCELLED)


@study_app.command("retrain")
def study_retrain(
    slug: Annotated[str, typer.Argument(help="The study, as in its link /s/SLUG.")],
    algorithm: Annotated[str | None, typer.Option(
        help="Fix the algorithm (ridge, adaboost, decision_tree, random_forest); default: best held-out R^2.")] = None,
    phase: Annotated[str, typer.Option(help="Whose labels: the train or the test phase's.")] = "train",
    human_version: Annotated[int | None, typer.Option(
        "--human-version", help="Human-model version to compute features against (default: the latest "
                                "approved; 0: the base human.pddl).")] = None,
    folds: Annotated[int, typer.Option(min=2, help="Held-out folds by problem.")] = 5,
    seed: Annotated[int, typer.Option(help="random_state of every estimator.")] = 0,
    json_output: JsonOption = False,
) -> None:
    """Retrain the explicability model from the study's labels and store it as a model version.

    Prints the fit and held-out R^2 of every algorithm compared; approve the version for
    generation with `explicable study approve-model SLUG N`."""
    from app.services import retraining

    with _reported(), _database() as (settings, factory):
        params = retraining.parameters(study=slug, phase=phase, human_version=human_version, algorithm=algorithm,
                                       folds=folds, seed=seed)
        view = _run_job(settings, factory, "retrain", params, quiet=json_output)
    if json_output:
        print_json(view.as_json())
    _finish(view)
    if not json_output:
        r = view.result or {}
        typer.echo(f"{'algorithm':<15} {'fit R^2':>8} {'held-out R^2':>13}")
        for s in r.get("scores", []):
            mark = "*" if s["algorithm"] == r.get("chosen") else " "
            typer.echo(f"{s['algorithm']:<14}{mark} {s['fit_r2']:8.4f} {s['heldout_r2']:13.4f}")
        typer.echo(f"model version {r.get('model_version')} ({r.get('chosen')}, {r.get('samples')} samples of "
                   f"{r.get('problems')} problems; M_H {'base' if r.get('human_version') is None else 'version ' + str(r.get('human_version'))}); "
                   f"approve it with `explicable study approve-model {slug} {r.get('model_version')}`")


@study_app.command("approve-model")
def study_approve_model(
    slug: Annotated[str, typer.Argument(help="The study.")],
    number: Annotated[int, typer.Argument(help="The model version generation should use.")],
    json_output: JsonOption = False,
) -> None:
    """Approve a model version: `study generate` uses the most recently approved one."""
    from app.services.model_versions import approve_model
    from app.services.study_package import latest_version

    with _reported(), _database() as (_settings_, factory), factory() as session:
        study, _ = latest_version(session, slug)
        view = approve_model(session, study_id=study.id, number=number,
                             approved_by=f"cli:{os.environ.get('USER', 'unknown')}")
    if json_output:
        print_json(view.as_json())
    else:
        typer.echo(f"{slug}: model version {view.number} ({view.algorithm}) approved for generation")


@study_app.command("generate")
def study_generate(
    slug: Annotated[str, typer.Argument(help="The study.")],
    model_version: Annotated[int | None, typer.Option(
        "--model-version", help="Model version to use (default: the approved one).")] = None,
    margin: Annotated[int, typer.Option(min=0, help="Cost allowed above the explicable cost.")] = DEFAULT_MARGIN,
    max_cost: Annotated[int | None, typer.Option(
        "--max-cost", min=0, help="A fixed cost bound (warned about when below a problem's explicable cost).")] = None,
    tolerance: Annotated[float | None, typer.Option(
        help=f"Scores this close count as equal, the cheaper plan wins (default: the study's, {DEFAULT_TOLERANCE}).")] = None,
    time_limit: Annotated[float, typer.Option(min=0.1, help="Seconds of search per test problem.")] = DEFAULT_TIME_LIMIT,
    json_output: JsonOption = False,
) -> None:
    """Generate explicable plans for every test problem with the approved model and its M_H."""
    from app.services import generation

    with _reported(), _database() as (settings, factory):
        with factory() as session:
            params = generation.parameters(session, study=slug, model_version=model_version, margin=margin,
                                           max_cost=max_cost, tolerance=tolerance, time_limit=time_limit)
        view = _run_job(settings, factory, "generate", params, quiet=json_output)
    for warning in (view.result or {}).get("warnings", []):
        typer.echo("warning: " + one_line(warning), err=True)
    if json_output:
        print_json(view.as_json())
    _finish(view)
    if not json_output:
        typer.echo(f"{'problem':<26} {'bound':>5} {'optimal':>7} {'score':>6}  {'pick':>4} {'score':>6}  same")
        for name, p in sorted((view.result or {}).get("problems", {}).items()):
            o, k = p["optimal"] or {}, p["pick"] or {}
            typer.echo(f"{name:<26} {p['max_cost']:>5} {o.get('cost', '-'):>7} {o.get('score', 0):6.3f}  "
                       f"{k.get('cost', '-'):>4} {k.get('score', 0):6.3f}  {'yes' if p['pick_is_optimal'] else 'no'}")
        typer.echo(f"generation job {view.id}; publish its picks with `explicable study publish {slug}`")


@study_app.command("publish")
def study_publish(
    slug: Annotated[str, typer.Argument(help="The study.")],
    job: Annotated[int | None, typer.Option(help="Generation job to publish (default: the latest succeeded).")] = None,
    switch: Annotated[bool, typer.Option("--switch/--no-switch",
                                         help="Also switch the study to its test phase.")] = True,
    json_output: JsonOption = False,
) -> None:
    """Make the test phase: per test problem the picked explicable plan and the optimal plan."""
    from app.services.publish import publish

    with _reported(), _database() as (_settings_, factory), factory() as session:
        view = publish(session, slug=slug, job_id=job, published_by=f"cli:{os.environ.get('USER', 'unknown')}",
                       switch_phase=switch)
    if json_output:
        print_json(view.as_json())
    else:
        typer.echo(f"{slug}: test phase published from generation job {view.job_id} (model version "
                   f"{view.model_version}): {view.plan_count} plans for {len(view.plans)} problems "
                   f"({view.same_plan} where the pick is the optimal plan)"
                   + ("; new participants now label the test plans" if switch else ""))


@study_app.command("results")
def study_results_command(
    slug: Annotated[str, typer.Argument(help="The study.")],
    output: Annotated[Path | None, typer.Option("-o", "--output", help="Folder for results.json, the SVG "
                                                                      "figures and test_labels.csv.")] = None,
    json_output: JsonOption = False,
) -> None:
    """The test phase's comparison: per problem the explicable and the optimal plan's mean score
    (95% CI, n) and cost; across problems the Wilcoxon signed-rank test and the cost paid."""
    from app.services.results import study_results, write_results

    with _reported(), _database() as (_settings_, factory), factory() as session:
        report = study_results(session, slug=slug, with_figures=output is not None)
    if output is not None:
        write_results(report, output)
    data = report.as_json()
    if json_output:
        print_json(data)
        return
    typer.echo(f"{'problem':<26} {'explicable':>22} {'optimal':>22}  cost paid")
    for p in data["problems"]:
        cells = []
        for role in ("explicable", "optimal"):
            r = p[role]
            ci = "" if r["ci95"] is None else f" [{r['ci95'][0]:.2f},{r['ci95'][1]:.2f}]"
            cells.append(f"{'-' if r['score'] is None else format(r['score'], '.2f')}{ci} n={r['n']}")
        typer.echo(f"{p['problem']:<26} {cells[0]:>22} {cells[1]:>22}  {p['cost_paid']}")
    c = data["comparison"]
    test = "no test" if c["p_value"] is None else f"W = {c['statistic']:g}, p = {c['p_value']:.4g}"
    typer.echo(f"Wilcoxon signed-rank over {c['nonzero']} problem(s) with differing scores: {test}; "
               f"rank-biserial r = {c['effect_size']}; cost paid {c['cost_paid']['total']} in all"
               + (f" ({c['note']})" if c["note"] else ""))
    if output is not None:
        typer.echo(f"results.json, figures and test_labels.csv written to {output}")


# ---------------------------------------------------------------------------------- jobs

jobs_app = typer.Typer(name="jobs", help="List, inspect, cancel and rerun tracked jobs.", no_args_is_help=True)
cli.add_typer(jobs_app, name="jobs")


@jobs_app.command("list")
def jobs_list(
    study: Annotated[str | None, typer.Option(help="Only this study's jobs.")] = None,
    limit: Annotated[int, typer.Option(min=1, help="At most this many, newest first.")] = 20,
    json_output: JsonOption = False,
) -> None:
    """The newest jobs with their status and progress."""
    from app.services.jobs import list_jobs
    from app.services.study_package import latest_version

    with _reported(), _database() as (_s, factory), factory() as session:
        study_id = latest_version(session, study)[0].id if study else None
        views = list_jobs(session, study_id=study_id, limit=limit)
    if json_output:
        print_json([v.as_json() for v in views])
        return
    for v in views:
        typer.echo(f"{v.id:>5}  {v.kind:<9} {v.status:<10} {v.percent:>3}%  {v.backend:<13} "
                   f"{one_line(v.error or v.progress_text)[:60]}")


@jobs_app.command("show")
def jobs_show(job_id: Annotated[int, typer.Argument(help="The job.")], json_output: JsonOption = False) -> None:
    """One job: its tasks, log and result."""
    from app.services.jobs import get_job

    with _reported(), _database() as (_s, factory), factory() as session:
        view = get_job(session, job_id=job_id)
    if json_output:
        print_json(view.as_json(with_log=True))
        return
    typer.echo(f"job {view.id} {view.kind}: {view.status} {view.percent}% ({view.backend})"
               + (f"; error: {view.error}" if view.error else ""))
    for t in view.tasks:
        typer.echo(f"  {t.key:<28} {t.status:<10} {round(100 * t.progress):>3}%  {t.worker or ''}")
    if view.log:
        typer.echo(view.log.rstrip())


@jobs_app.command("cancel")
def jobs_cancel(job_id: Annotated[int, typer.Argument(help="The job.")], json_output: JsonOption = False) -> None:
    """Stop a job: queued tasks are dropped, running ones stop within a second or two."""
    from app.services.jobs import cancel_job

    with _reported(), _database() as (_s, factory), factory() as session:
        view = cancel_job(session, job_id=job_id)
    if json_output:
        print_json(view.as_json())
    else:
        typer.echo(f"job {view.id}: cancel requested ({view.status})")


@jobs_app.command("rerun")
def jobs_rerun(job_id: Annotated[int, typer.Argument(help="A failed or cancelled job.")],
               json_output: JsonOption = False) -> None:
    """Start a finished job again, with the same parameters, as a new queued job."""
    from app.services.jobs import rerun_job

    with _reported(), _database() as (settings, factory), factory() as session:
        view = rerun_job(session, settings, job_id=job_id)
    if json_output:
        print_json(view.as_json())
    else:
        typer.echo(f"job {view.id} queued ({view.backend}), a rerun of job {job_id}")
