"""The participant's pages: study link, consent, instructions, plans, questionnaire, completion.

Every action is a plain HTML form POST that works without JavaScript (and that a program can
drive); htmx and static/js/plan.js only enhance it. Every POST answers after its one transaction
committed: a 303 to the next page for a plain form, a small fragment or JSON for htmx/fetch.

Routes only route: each reads and checks what the request carried (form fields, numbers, the
form token) on the event loop, makes one `await db.run(service, ...)` call, where the services
query and write in one session, and renders the typed view it gets back. Pages answer GET and
HEAD.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, RedirectResponse, Response

from app.clock import utcnow
from app.config import Settings
from app.deps import (
    VISITOR_COOKIE,
    client_address,
    database,
    limits_of,
    session_token,
    set_cookie,
    set_participant_cookie,
    settings_of,
)
from app.errors import InvalidInput
from app.forms import optional_whole_number, query_fields, read_form, whole_number
from app.schemas import LabelSaved, StepShownAck
from app.security import anonymous_id, check_form_token, format_resume_code, issue_form_token, new_secret
from app.services import participant_actions as actions
from app.services import participant_pages as pages
from app.services.flow import ProlificParams, parse_label_value
from app.services.views import ConsentPage, Entered, ParticipantView, Redirect
from app.templating import is_htmx, render

router = APIRouter()
PAGE = ["GET", "HEAD"]


def _wants_json(request: Request) -> bool:
    return "application/json" in request.headers.get("accept", "")


def _see_other(url: str) -> RedirectResponse:
    return RedirectResponse(url, status_code=303)


def _page(request: Request, settings: Settings, participant: ParticipantView, template: str,
          context: dict[str, Any], *, status_code: int = 200, block: str | None = None) -> Response:
    """A participant's page, with a fresh form token bound to their session and their resume code."""
    token = issue_form_token(settings.secret_key, participant.session_token)
    code = format_resume_code(participant.resume_code) if participant.resume_code else None
    return render(request, template, {"csrf": token, "participant": participant, "resume_code": code, **context},
                  status_code=status_code, block=block)


def _entered(settings: Settings, entered: Entered) -> Response:
    response = _see_other(entered.next_url)
    set_participant_cookie(response, settings, entered.slug, entered.session_token)
    return response


def _form_token(request: Request, settings: Settings, slug: str, fields: dict[str, str]) -> str | None:
    """Check the form's token against this browser's session cookie before any database work:
    the token is an HMAC of the cookie, so a forged or foreign form never reaches a thread."""
    token = session_token(request, slug)
    check_form_token(settings.secret_key, token, fields.get("csrf"), max_age=settings.csrf_max_age_seconds)
    return token


def _plan_address(request: Request) -> tuple[str, str]:
    """The slug and assignment id of a per-step route, as the path has them: read here rather
    than declared, since FastAPI solves declared parameters anew on every request and these two
    routes take most of a launch's requests (both are checked where they are used)."""
    return request.path_params["slug"], request.path_params["assignment_id"]


def _assignment_id(raw: str) -> int:
    return whole_number(raw, "assignment id")


# --- landing and study link -------------------------------------------------------------------


@router.api_route("/", methods=PAGE)
async def landing(request: Request) -> Response:
    db = database(request)
    return render(request, "landing.html", {"studies": await db.run(pages.landing, now=utcnow())})


@router.api_route("/s/{slug}", methods=PAGE)
async def study_link(request: Request, slug: str) -> Response:
    """The study link. This browser's own participant resumes where they left off; anyone else,
    PROLIFIC_PID or not, sees the consent page (the answer is the same whether the PID is known)."""
    db = database(request)
    settings = settings_of(request)
    query = query_fields(request)
    prolific = ProlificParams.parse(query.get("PROLIFIC_PID"), query.get("STUDY_ID"), query.get("SESSION_ID"))
    found = await db.run(pages.study_link, slug=slug, token=session_token(request, slug), now=utcnow())
    if isinstance(found, Redirect):
        return _see_other(found.url)
    if not isinstance(found, ConsentPage):  # not offered: closed, between phases, full
        return render(request, "message.html", {"title": found.visitor_title, "message": found.visitor_message},
                      status_code=410)
    visitor = request.cookies.get(VISITOR_COOKIE)
    if not pages.valid_token(visitor):
        visitor = new_secret()
    response = render(request, "consent.html", {
        "study": found.study, "version": found.version, "phase": found.phase, "prolific": prolific,
        "csrf": issue_form_token(settings.secret_key, visitor),
    })
    set_cookie(response, settings, VISITOR_COOKIE, visitor)
    return response


@router.post("/s/{slug}/consent")
async def give_consent(request: Request, slug: str) -> Response:
    db = database(request)
    settings = settings_of(request)
    limits = limits_of(request)
    fields = await read_form(request)
    visitor = request.cookies.get(VISITOR_COOKIE)
    check_form_token(settings.secret_key, visitor, fields.get("csrf"), max_age=settings.csrf_max_age_seconds)
    assert visitor is not None  # check_form_token refused a missing visitor
    prolific = ProlificParams.parse(fields.get("PROLIFIC_PID"), fields.get("STUDY_ID"), fields.get("SESSION_ID"))
    decision = fields.get("decision", "")
    if decision == "decline":
        return render(request, "message.html", {"title": "You chose not to take part",
                      "message": "Nothing about you was stored. You can close this tab; if you came from "
                                 "Prolific, please return the study there."})
    if decision != "consent":
        raise InvalidInput("Choose whether you consent to take part.")
    address = client_address(request)
    limits.new_participants.check(address)
    try:
        entered = await db.run(
            actions.give_consent, slug=slug, token=session_token(request, slug), external_id=prolific.pid or anonymous_id(visitor),
            anonymous=prolific.pid is None, prolific=prolific, user_agent=request.headers.get("user-agent"),
            now=utcnow())
    except actions.ResumeNeeded:
        limits.resume_failures.record(address)
        return render(request, "resume.html", {"slug": slug, "csrf": issue_form_token(settings.secret_key, visitor),
                                               "already": True})
    if entered.created:
        limits.new_participants.record(address)
    return _entered(settings, entered)


@router.api_route("/s/{slug}/resume", methods=PAGE)
async def resume_form(request: Request, slug: str) -> Response:
    settings = settings_of(request)
    visitor = request.cookies.get(VISITOR_COOKIE)
    if not pages.valid_token(visitor):
        visitor = new_secret()
    response = render(request, "resume.html", {"slug": slug, "csrf": issue_form_token(settings.secret_key, visitor),
                                               "already": False})
    set_cookie(response, settings, VISITOR_COOKIE, visitor)
    return response


@router.post("/s/{slug}/resume")
async def resume(request: Request, slug: str) -> Response:
    """Continue on this device with the resume code the participant's pages show."""
    db = database(request)
    settings = settings_of(request)
    limits = limits_of(request)
    fields = await read_form(request)
    check_form_token(settings.secret_key, request.cookies.get(VISITOR_COOKIE), fields.get("csrf"),
                     max_age=settings.csrf_max_age_seconds)
    address = client_address(request)
    limits.resume_failures.check(address)
    try:
        entered = await db.run(actions.resume, slug=slug, typed_code=fields.get("code", ""))
    except InvalidInput:
        limits.resume_failures.record(address)
        raise
    return _entered(settings, entered)


# --- instructions ------------------------------------------------------------------------------


@router.api_route("/s/{slug}/instructions", methods=PAGE)
async def instructions(request: Request, slug: str) -> Response:
    db = database(request)
    settings = settings_of(request)
    found = await db.run(pages.instructions_page, slug=slug, token=session_token(request, slug))
    if isinstance(found, Redirect):
        return _see_other(found.url)
    return _page(request, settings, found.participant, "instructions.html",
                 {"study": found.study, "version": found.version, "phase": found.phase})


@router.post("/s/{slug}/start")
async def start(request: Request, slug: str) -> Response:
    db = database(request)
    settings = settings_of(request)
    token = _form_token(request, settings, slug, await read_form(request))
    found = await db.run(actions.start, slug=slug, token=token, now=utcnow(), idle_minutes=settings.slot_idle_minutes)
    return _see_other(found.url)


# --- plans -------------------------------------------------------------------------------------


@router.api_route("/s/{slug}/plans/{assignment_id}", methods=PAGE)
async def plan_page(request: Request, slug: str, assignment_id: str) -> Response:
    db = database(request)
    settings = settings_of(request)
    query = query_fields(request)
    step = optional_whole_number(query.get("step"), "step")
    found = await db.run(pages.plan_page, slug=slug, token=session_token(request, slug),
                         assignment_id=_assignment_id(assignment_id), focus_step=step)
    if isinstance(found, Redirect):
        return _see_other(found.url)
    return _page(request, settings, found.participant, "plan.html", {"page": found, "study": found.study,
                                                                     "version": found.version})


@router.post("/s/{slug}/plans/{assignment_id}/shown")
async def step_shown(request: Request) -> Response:
    """The animation showed a step (or, without JavaScript, "save labels and show the next step")."""
    slug, assignment_id = _plan_address(request)
    db = database(request)
    settings = settings_of(request)
    fields = await read_form(request)
    token = _form_token(request, settings, slug, fields)
    number = _assignment_id(assignment_id)
    step = whole_number(fields.get("step"), "step")
    found = await db.run(actions.step_shown, slug=slug, token=token, assignment_id=number,
                         plan_key=fields.get("plan", ""), step=step, labels=fields, now=utcnow(),
                         idle_minutes=settings.slot_idle_minutes)
    if is_htmx(request) or _wants_json(request):
        return JSONResponse(StepShownAck(step=step).model_dump())
    return _see_other(found.url)


@router.post("/s/{slug}/plans/{assignment_id}/labels")
async def save_label(request: Request) -> Response:
    slug, assignment_id = _plan_address(request)
    db = database(request)
    settings = settings_of(request)
    fields = await read_form(request)
    token = _form_token(request, settings, slug, fields)
    number = _assignment_id(assignment_id)
    step = whole_number(fields.get("step"), "step")
    value = parse_label_value(fields.get("value"))
    stored = await db.run(actions.save_label, slug=slug, token=token, assignment_id=number,
                          plan_key=fields.get("plan", ""), step=step, value=value, now=utcnow(),
                          idle_minutes=settings.slot_idle_minutes)
    if _wants_json(request):
        return JSONResponse(LabelSaved(step=stored.step, value=stored.value).model_dump())  # type: ignore[arg-type]
    if is_htmx(request):
        return render(request, "plan.html", {"row": {"step": stored.step, "label": stored.value}, "saved": True},
                      block="label_status")
    return _see_other(stored.next_url)


@router.post("/s/{slug}/plans/{assignment_id}")
async def submit_plan(request: Request, slug: str, assignment_id: str) -> Response:
    db = database(request)
    settings = settings_of(request)
    fields = await read_form(request)
    token = _form_token(request, settings, slug, fields)
    found = await db.run(actions.submit_plan, slug=slug, token=token, assignment_id=_assignment_id(assignment_id),
                         plan_key=fields.get("plan", ""), labels=fields, now=utcnow(),
                         idle_minutes=settings.slot_idle_minutes)
    return _see_other(found.url)


# --- questionnaire and completion --------------------------------------------------------------


@router.api_route("/s/{slug}/questionnaire", methods=PAGE)
async def questionnaire(request: Request, slug: str) -> Response:
    db = database(request)
    settings = settings_of(request)
    found = await db.run(pages.questionnaire_page, slug=slug, token=session_token(request, slug))
    if isinstance(found, Redirect):
        return _see_other(found.url)
    return _page(request, settings, found.participant, "questionnaire.html", {
        "study": found.study, "version": found.version, "questions": found.version.questionnaire,
        "progress": found.progress})


@router.post("/s/{slug}/questionnaire")
async def answer_questionnaire(request: Request, slug: str) -> Response:
    db = database(request)
    settings = settings_of(request)
    fields = await read_form(request)
    token = _form_token(request, settings, slug, fields)
    found = await db.run(actions.submit_questionnaire, slug=slug, token=token, fields=fields, now=utcnow())
    return _see_other(found.url)


@router.api_route("/s/{slug}/done", methods=PAGE)
async def done(request: Request, slug: str) -> Response:
    db = database(request)
    settings = settings_of(request)
    found = await db.run(pages.done_page, slug=slug, token=session_token(request, slug))
    if isinstance(found, Redirect):
        return _see_other(found.url)
    return _page(request, settings, found.participant, "done.html", {
        "study": found.study, "version": found.version, "code": found.code, "redirect": found.redirect})


@router.api_route("/s/{slug}/full", methods=PAGE)
async def no_places(request: Request, slug: str) -> Response:
    """No plan had a free place when this participant started. Each visit checks again (the
    page reloads itself), so they get in as soon as idle participants' places come free."""
    db = database(request)
    settings = settings_of(request)
    found = await db.run(actions.recheck_places, slug=slug, token=session_token(request, slug), now=utcnow(),
                         idle_minutes=settings.slot_idle_minutes)
    if isinstance(found, Redirect):
        return _see_other(found.url)
    return _page(request, settings, found.participant, "no_places.html",
                 {"study": found.study, "version": found.version})


# FastAPI tries the routes in order, at a few microseconds each: the requests a participant
# makes for every step (about 85% of a launch's) are tried first. No two paths here overlap.
_PER_STEP = {"/s/{slug}/plans/{assignment_id}/shown", "/s/{slug}/plans/{assignment_id}/labels"}
router.routes.sort(key=lambda route: getattr(route, "path", "") not in _PER_STEP)
