"""The console's loop under /admin: retrain, approve a model version, generate, change a pick,
publish the test phase, read the results, and follow every job with a live progress bar.

Long work runs as jobs (`app.jobs`): a form starts one and lands on its page, which polls
with htmx while the job runs and reloads once it has finished (`HX-Refresh`), showing what it
made; the cancel and rerun buttons are plain forms. Every page also works without JavaScript
(reload to see progress). Routes only route: each makes `await db.run(service, ...)` calls into
`app.services.loop_pages` and renders the typed view it gets back.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, FastAPI, Path, Request
from fastapi.responses import RedirectResponse, Response

from app.admin_deps import AdminFormDep, ResearcherDep, form_token
from app.deps import DatabaseDep, SettingsDep
from app.forms import choice, optional_decimal, optional_whole_number, read_form, whole_number
from app.services import jobs as job_service
from app.services import loop_pages, pilot_jobs
from app.services.accounts import UserView
from app.services.publish import publish
from app.templating import is_htmx, render

router = APIRouter(prefix="/admin")

Slug = Annotated[str, Path(max_length=100, pattern=r"^[A-Za-z0-9_-]+$")]
JobId = Annotated[int, Path(ge=1, le=2**31 - 1)]
Figure = Annotated[str, Path(max_length=40, pattern=r"^[a-z_]+$")]
# matplotlib's SVG styles its shapes with style attributes and a <style> element (so does a pilot's
# report.html); neither holds any script, so their own policy allows inline styles and nothing else.
SVG_POLICY = "default-src 'none'; style-src 'unsafe-inline'; img-src data:"


def _see_other(url: str) -> RedirectResponse:
    return RedirectResponse(url, status_code=303)


def _page(request: Request, settings: SettingsDep, user: UserView, template: str, context: dict[str, object],
          *, block: str | None = None) -> Response:
    response = render(request, f"admin/{template}", {"user": user, "csrf": form_token(request, settings), **context},
                      block=block)
    response.headers["Cache-Control"] = "no-store"
    return response


def _svg(text: str) -> Response:
    return Response(text, media_type="image/svg+xml", headers={
        "Content-Security-Policy": SVG_POLICY, "Cache-Control": "no-store"})


# --- the loop page -------------------------------------------------------------------------------


@router.get("/studies/{slug}/loop")
async def loop(request: Request, slug: Slug, user: ResearcherDep, db: DatabaseDep,
               settings: SettingsDep) -> Response:
    """Retrain, approve, generate, publish: each step's form and what the steps made so far."""
    if is_htmx(request):
        jobs = await db.run(loop_pages.study_jobs, slug=slug)
        return _page(request, settings, user, "_jobs.html", {"slug": slug, "jobs": jobs})
    page = await db.run(loop_pages.loop_page, slug=slug)
    return _page(request, settings, user, "loop.html", {"p": page, "slug": slug, "jobs": page.jobs})


@router.post("/studies/{slug}/retrain")
async def retrain(request: Request, slug: Slug, user: AdminFormDep, db: DatabaseDep,
                  settings: SettingsDep) -> Response:
    form = await read_form(request)
    algorithm = choice(form.get("algorithm", "best"), "algorithm", ("best", *loop_pages.ALGORITHMS))
    phase = choice(form.get("phase", "train"), "phase", ("train", "test"))
    human = form.get("human_version", "latest")
    human_version = None if human == "latest" else whole_number(human, "human_version")
    job = await db.run(loop_pages.start_retrain, settings=settings, slug=slug,
                       algorithm=None if algorithm == "best" else algorithm, phase=phase,
                       human_version=human_version, started_by=user.email)
    return _see_other(f"/admin/jobs/{job.id}")


@router.post("/studies/{slug}/models/{number}/approve")
async def approve_model(slug: Slug, number: Annotated[int, Path(ge=1, le=1_000_000)], user: AdminFormDep,
                        db: DatabaseDep) -> Response:
    await db.run(loop_pages.approve, slug=slug, number=number, approved_by=user.email)
    return _see_other(f"/admin/studies/{slug}/loop#models")


@router.post("/studies/{slug}/generate")
async def generate(request: Request, slug: Slug, user: AdminFormDep, db: DatabaseDep,
                   settings: SettingsDep) -> Response:
    form = await read_form(request)
    job = await db.run(loop_pages.start_generation, settings=settings, slug=slug,
                       margin=optional_whole_number(form.get("margin"), "margin"),
                       max_cost=optional_whole_number(form.get("max_cost"), "max_cost"),
                       tolerance=optional_decimal(form.get("tolerance"), "tolerance", low=0, high=1),
                       time_limit=optional_decimal(form.get("time_limit"), "time_limit", low=0.1, high=86_400),
                       started_by=user.email)
    return _see_other(f"/admin/jobs/{job.id}")


@router.post("/studies/{slug}/publish")
async def publish_test_phase(request: Request, slug: Slug, user: AdminFormDep, db: DatabaseDep) -> Response:
    form = await read_form(request)
    job_id = optional_whole_number(form.get("job"), "job")
    await db.run(publish, slug=slug, job_id=job_id, published_by=user.email,
                 switch_phase=form.get("switch_phase") == "yes")
    return _see_other(f"/admin/studies/{slug}/loop#publish")


@router.post("/studies/{slug}/pilot")
async def pilot(request: Request, slug: Slug, user: AdminFormDep, db: DatabaseDep,
                settings: SettingsDep) -> Response:
    """A pilot (or a sweep of pilots) with simulated participants, on a throwaway server."""
    form = await read_form(request)
    sweep_text = form.get("sweep", "").replace(" ", "")
    sweep = [whole_number(n, "sweep") for n in sweep_text.split(",")] if sweep_text else None
    algorithm = choice(form.get("algorithm", "best"), "algorithm", ("best", *loop_pages.ALGORITHMS))
    given = {
        "participants": optional_whole_number(form.get("participants"), "participants"),
        "test_participants": optional_whole_number(form.get("test_participants"), "test_participants"),
        "noise": optional_decimal(form.get("noise"), "noise", low=0, high=1),
        "seed": optional_whole_number(form.get("seed"), "seed"),
        "search_seconds": optional_decimal(form.get("search_seconds"), "search_seconds", low=0.1, high=3600),
        "seeds": optional_whole_number(form.get("seeds"), "seeds"),
    }
    job = await db.run(loop_pages.start_pilot, settings=settings, slug=slug, sweep=sweep,
                       algorithm=None if algorithm == "best" else algorithm, started_by=user.email,
                       options={k: v for k, v in given.items() if v is not None})
    return _see_other(f"/admin/jobs/{job.id}")


# --- results ------------------------------------------------------------------------------------------


@router.get("/studies/{slug}/results")
async def results(request: Request, slug: Slug, user: ResearcherDep, db: DatabaseDep,
                  settings: SettingsDep) -> Response:
    """The test phase: explicable against optimal plans per problem, the Wilcoxon test, figures."""
    page = await db.run(loop_pages.results_page, slug=slug)
    return _page(request, settings, user, "results.html", {"r": page})


@router.get("/studies/{slug}/results/{figure}.svg")
async def results_figure(slug: Slug, figure: Figure, user: ResearcherDep, db: DatabaseDep) -> Response:
    return _svg(await db.run(loop_pages.results_figure, slug=slug, name=f"{figure}.svg"))


# --- jobs ------------------------------------------------------------------------------------------------


@router.get("/jobs/{job_id}")
async def job(request: Request, job_id: JobId, user: ResearcherDep, db: DatabaseDep,
              settings: SettingsDep) -> Response:
    """One job: its progress (polled while it runs) and, once there is some, what it made."""
    page = await db.run(loop_pages.job_page, job_id=job_id)
    if is_htmx(request):
        response = _page(request, settings, user, "job.html", {"j": page}, block="live")
        if page.job.finished:
            response.headers["HX-Refresh"] = "true"  # the whole page then shows the results
        return response
    return _page(request, settings, user, "job.html", {"j": page})


@router.get("/jobs/{job_id}/figures/{figure}.svg")
async def job_figure(job_id: JobId, figure: Figure, user: ResearcherDep, db: DatabaseDep) -> Response:
    return _svg(await db.run(loop_pages.job_figure, job_id=job_id, name=f"{figure}.svg"))


@router.get("/jobs/{job_id}/reports/{key}.html")
async def pilot_report(job_id: JobId, key: Annotated[str, Path(pattern=r"^n[0-9]{1,4}-s[0-9]{1,9}$")],
                       user: ResearcherDep, db: DatabaseDep) -> Response:
    """One pilot run's report.html (its own styles and inline SVG figures, no script)."""
    html = await db.run(pilot_jobs.report_html, job_id=job_id, key=key)
    return Response(html, media_type="text/html; charset=utf-8", headers={
        "Content-Security-Policy": SVG_POLICY, "Cache-Control": "no-store"})


@router.post("/jobs/{job_id}/cancel")
async def cancel(job_id: JobId, user: AdminFormDep, db: DatabaseDep) -> Response:
    await db.run(job_service.cancel_job, job_id=job_id)
    return _see_other(f"/admin/jobs/{job_id}")


@router.post("/jobs/{job_id}/rerun")
async def rerun(job_id: JobId, user: AdminFormDep, db: DatabaseDep, settings: SettingsDep) -> Response:
    job = await db.run(job_service.rerun_job, settings=settings, job_id=job_id, started_by=user.email)
    return _see_other(f"/admin/jobs/{job.id}")


@router.post("/jobs/{job_id}/pick")
async def pick(request: Request, job_id: JobId, user: AdminFormDep, db: DatabaseDep) -> Response:
    form = await read_form(request)
    problem = form.get("problem", "")
    await db.run(loop_pages.change_pick, job_id=job_id, problem=problem, choice=form.get("choice", ""))
    return _see_other(f"/admin/jobs/{job_id}#problem-{problem}")


def register(app: FastAPI) -> None:
    app.include_router(router)
