"""The participant's pages: study link, consent, instructions, plans, questionnaire, completion.

Every action is a plain HTML form POST that works without JavaScript (and that a program can
drive); htmx and static/js/plan.js only enhance it. Every POST answers after its one transaction
committed: a 303 to the next page for a plain form, a small fragment or JSON for htmx/fetch.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Form, Query, Request
from fastapi.responses import JSONResponse, RedirectResponse, Response
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.config import project_root
from app.db import run_write
from app.deps import (
    VISITOR_COOKIE,
    AssignmentDep,
    ParticipantDep,
    ParticipantFormDep,
    SessionDep,
    SettingsDep,
    StudyDep,
    participant_cookie,
)
from app.errors import InvalidInput
from app.models import Assignment, Label, Participant, StepShown, Study, StudyVersion, utcnow
from app.schemas import LabelSaved, StepShownAck
from app.security import anonymous_id, check_form_token, issue_form_token, new_secret
from app.services import flow, offer
from app.services.phase import phase_view
from app.services.wording import describe_action, describe_atom, phrase_order, phrasebook_of
from app.templating import is_htmx, render

router = APIRouter()


def _wants_json(request: Request) -> bool:
    return "application/json" in request.headers.get("accept", "")


def _see_other(url: str) -> RedirectResponse:
    return RedirectResponse(url, status_code=303)


def current_url(session: Session, study: Study, participant: Participant) -> str:
    """Where this participant is in the study: the page to resume on."""
    base = f"/s/{study.slug}"
    if participant.stage == "instructions":
        return f"{base}/instructions"
    if participant.stage == "labelling":
        next_id = session.scalar(
            select(Assignment.id).where(Assignment.participant_id == participant.id, Assignment.status == "active")
            .order_by(Assignment.position, Assignment.id).limit(1)
        )
        if next_id is not None:
            return f"{base}/plans/{next_id}"
    if participant.stage == "questionnaire":
        return f"{base}/questionnaire"
    if participant.stage == "no_places":
        return f"{base}/full"
    return f"{base}/done"


def _set_participant_cookie(response: Response, request: Request, study: Study, participant: Participant) -> None:
    response.set_cookie(participant_cookie(study.slug), participant.session_token, max_age=60 * 60 * 24 * 90,
                        path=f"/s/{study.slug}", httponly=True, samesite="lax",
                        secure=request.url.scheme == "https")


def _version(session: Session, participant: Participant) -> StudyVersion:
    version = session.get(StudyVersion, participant.study_version_id)
    assert version is not None
    return version


def _progress(session: Session, participant: Participant) -> dict[str, int]:
    assignments = session.scalars(select(Assignment).where(Assignment.participant_id == participant.id)).all()
    positions = {a.position for a in assignments if a.status != "lapsed"}
    done = {a.position for a in assignments if a.status == "completed"}
    return {"total": len(positions), "done": len(done)}


def _page(request: Request, settings: Any, participant: Participant, template: str,
          context: dict[str, Any], *, status_code: int = 200, block: str | None = None) -> Response:
    token = issue_form_token(settings.secret_key, participant.session_token)
    return render(request, template, {"csrf": token, "participant": participant, **context},
                  status_code=status_code, block=block)


# --- landing and study link -------------------------------------------------------------------


@router.get("/")
def landing(request: Request, session: SessionDep) -> Response:
    return render(request, "landing.html", {"studies": offer.offered_studies(session, now=utcnow())})


@router.get("/s/{slug}")
def study_link(
    request: Request, study: StudyDep, session: SessionDep, settings: SettingsDep,
    prolific_pid: Annotated[str | None, Query(alias="PROLIFIC_PID", max_length=200)] = None,
    prolific_study: Annotated[str | None, Query(alias="STUDY_ID", max_length=200)] = None,
    prolific_session: Annotated[str | None, Query(alias="SESSION_ID", max_length=200)] = None,
) -> Response:
    """The study link. A known participant (by PROLIFIC_PID, else by this browser's cookie)
    resumes where they left off; anyone else sees the consent page."""
    prolific = flow.ProlificParams.parse(prolific_pid, prolific_study, prolific_session)
    participant = None
    if prolific.pid is not None:
        participant = flow.find_participant(session, study, prolific.pid)
    else:
        token = request.cookies.get(participant_cookie(study.slug))
        if token:
            participant = session.scalar(select(Participant).where(Participant.session_token == token,
                                                                   Participant.study_id == study.id))
    if participant is not None:
        response = _see_other(current_url(session, study, participant))
        _set_participant_cookie(response, request, study, participant)
        return response
    version = flow.latest_version(session, study)
    offered = offer.study_offer(session, study=study, now=utcnow())
    if not offered.offered:
        return render(request, "message.html", {"title": offered.visitor_title, "message": offered.visitor_message},
                      status_code=410)
    visitor = request.cookies.get(VISITOR_COOKIE) or new_secret()
    response = render(request, "consent.html", {
        "study": study, "version": version, "phase": offered.phase, "prolific": prolific,
        "csrf": issue_form_token(settings.secret_key, visitor),
    })
    response.set_cookie(VISITOR_COOKIE, visitor, max_age=60 * 60 * 24 * 90, httponly=True, samesite="lax",
                        secure=request.url.scheme == "https")
    return response


@router.post("/s/{slug}/consent")
def give_consent(
    request: Request, study: StudyDep, session: SessionDep, settings: SettingsDep,
    csrf: Annotated[str, Form()] = "",
    decision: Annotated[str, Form()] = "",
    prolific_pid: Annotated[str | None, Form(alias="PROLIFIC_PID", max_length=200)] = None,
    prolific_study: Annotated[str | None, Form(alias="STUDY_ID", max_length=200)] = None,
    prolific_session: Annotated[str | None, Form(alias="SESSION_ID", max_length=200)] = None,
) -> Response:
    visitor = request.cookies.get(VISITOR_COOKIE)
    check_form_token(settings.secret_key, visitor, csrf, max_age=settings.csrf_max_age_seconds)
    prolific = flow.ProlificParams.parse(prolific_pid, prolific_study, prolific_session)
    if decision == "decline":
        return render(request, "message.html", {"title": "You chose not to take part",
                      "message": "Nothing about you was stored. You can close this tab; if you came from "
                                 "Prolific, please return the study there."})
    if decision != "consent":
        raise InvalidInput("Choose whether you consent to take part.")
    assert visitor is not None  # check_form_token refused a missing visitor
    external_id = prolific.pid or anonymous_id(visitor)
    now = utcnow()
    participant = run_write(session, lambda s: flow.consent(
        s, study_id=study.id, external_id=external_id, prolific=prolific,
        user_agent=request.headers.get("user-agent"), now=now))
    response = _see_other(current_url(session, study, participant))
    _set_participant_cookie(response, request, study, participant)
    return response


# --- instructions ------------------------------------------------------------------------------


@router.get("/s/{slug}/instructions")
def instructions(request: Request, study: StudyDep, participant: ParticipantDep, session: SessionDep,
                 settings: SettingsDep) -> Response:
    if participant.stage != "instructions":
        return _see_other(current_url(session, study, participant))
    version = _version(session, participant)
    return _page(request, settings, participant, "instructions.html", {
        "study": study, "version": version, "phase": phase_view(session, version=version, phase=participant.phase)})


@router.post("/s/{slug}/start")
def start(study: StudyDep, participant: ParticipantFormDep, session: SessionDep) -> Response:
    now = utcnow()
    run_write(session, lambda s: flow.start(s, participant, now))
    return _see_other(current_url(session, study, participant))


# --- plans -------------------------------------------------------------------------------------


def _predicate(atom: str) -> str:
    return atom.strip("()").split(" ", 1)[0]


def renderer_name(version: StudyVersion) -> str:
    """The study's renderer if static/js/renderers/ has it, else the generic one."""
    name = str(version.settings.get("renderer") or "generic")
    known = name.isidentifier() and (project_root() / "static" / "js" / "renderers" / f"{name}.js").is_file()
    return name if known else "generic"


def _plan_context(session: Session, study: Study, participant: Participant, assignment: Assignment,
                  focus_step: int | None) -> dict[str, Any]:
    version = _version(session, participant)
    plan = assignment.plan
    renderer = renderer_name(version)
    words = phrasebook_of(version)
    shown = {r.step: r for r in session.scalars(select(StepShown).where(StepShown.assignment_id == assignment.id))}
    labels = {r.step: r.value for r in session.scalars(select(Label).where(Label.assignment_id == assignment.id))}
    frames = plan.animation["steps"]
    # Facts no action changes (the road map) go in a folded list; older imports lack "fluents".
    fluents = set(plan.animation.get("fluents") or {_predicate(a) for a in plan.animation["initial"]})
    rows = [{
        "step": k, "action": frame["action"], "words": describe_action(frame["action"]),
        "shown": k in shown, "label": labels.get(k),
        "added": [describe_atom(a, words) for a in frame["added"]],
        "deleted": [describe_atom(a, words) for a in frame["deleted"]],
    } for k, frame in enumerate(frames, start=1)]
    next_unshown = next((r["step"] for r in rows if not r["shown"]), None)
    progress = _progress(session, participant)
    positions = sorted(set(session.scalars(select(Assignment.position).where(
        Assignment.participant_id == participant.id, Assignment.status != "lapsed"))))
    position = positions.index(assignment.position) + 1 if assignment.position in positions else None
    return {
        "study": study, "version": version, "assignment": assignment, "plan": plan, "rows": rows,
        "renderer": renderer, "next_unshown": next_unshown, "progress": progress, "position": position,
        "focus_step": focus_step,
        "initial_words": [describe_atom(a, words) for a in sorted(
            (a for a in plan.animation["initial"] if _predicate(a) in fluents), key=phrase_order(words))],
        "static_words": [describe_atom(a, words) for a in plan.animation["initial"]
                         if _predicate(a) not in fluents],
        "goal_words": [describe_atom(a, words) for a in plan.animation["goal"]],
        "all_labelled": all(r["label"] is not None for r in rows),
        "player": {
            "renderer": renderer, "initial": plan.animation["initial"], "goal": plan.animation["goal"],
            "objects": plan.animation.get("objects", {}), "steps": frames,
            "shown": sorted(shown), "labels": {str(k): v for k, v in labels.items()},
            "urls": {"shown": f"/s/{study.slug}/plans/{assignment.id}/shown",
                     "label": f"/s/{study.slug}/plans/{assignment.id}/labels"},
            "plan": plan.key,
        },
    }


@router.get("/s/{slug}/plans/{assignment_id}")
def plan_page(request: Request, study: StudyDep, participant: ParticipantDep, assignment: AssignmentDep,
              session: SessionDep, settings: SettingsDep,
              step: Annotated[int | None, Query(ge=0, le=10_000)] = None) -> Response:
    now = utcnow()
    run_write(session, lambda s: flow.touch(s, participant, now))
    session.refresh(assignment)
    if assignment.status != "active":
        return _see_other(current_url(session, study, participant))
    context = _plan_context(session, study, participant, assignment, step)
    return _page(request, settings, participant, "plan.html", context)


def _check_plan_key(assignment: Assignment, key: str) -> None:
    if key != assignment.plan.key:
        raise InvalidInput(f"This form is for plan {key!r}, not for the plan at this address; reload the page.")


@router.post("/s/{slug}/plans/{assignment_id}/shown")
async def step_shown(request: Request, study: StudyDep, participant: ParticipantFormDep,
                     assignment: AssignmentDep, session: SessionDep) -> Response:
    """The animation showed a step. Without JavaScript this is the "show next step" button of the
    plan form, so the labels ticked so far are saved in the same transaction."""
    form = await request.form()
    fields = {k: v for k, v in form.items() if isinstance(v, str)}
    _check_plan_key(assignment, fields.get("plan", ""))
    step = _int_field(fields, "step")
    labels = flow.parse_plan_labels(fields, len(assignment.plan.steps))
    now = utcnow()

    def work(s: Session) -> None:
        flow.record_shown(s, participant, assignment, step, now)
        for labelled_step, value in sorted(labels.items()):
            flow.record_label(s, participant, assignment, labelled_step, value, now)

    run_write(session, work)
    if is_htmx(request) or _wants_json(request):
        return JSONResponse(StepShownAck(step=step).model_dump())
    return _see_other(f"/s/{study.slug}/plans/{assignment.id}?step={step}#step-{step}")


def _int_field(fields: dict[str, str], name: str) -> int:
    raw = fields.get(name, "")
    if not raw.strip().isdigit():
        raise InvalidInput(f"{name} must be a whole number.")
    return int(raw)


@router.post("/s/{slug}/plans/{assignment_id}/labels")
def save_label(request: Request, study: StudyDep, participant: ParticipantFormDep, assignment: AssignmentDep,
               session: SessionDep, settings: SettingsDep, step: Annotated[int, Form()],
               value: Annotated[str, Form()], plan: Annotated[str, Form()] = "") -> Response:
    _check_plan_key(assignment, plan)
    label_value = flow.parse_label_value(value)
    now = utcnow()
    label = run_write(session, lambda s: flow.record_label(s, participant, assignment, step, label_value, now))
    if _wants_json(request):
        return JSONResponse(LabelSaved(step=step, value=label.value).model_dump())
    if is_htmx(request):
        return _page(request, settings, participant, "plan.html",
                     {"row": {"step": step, "label": label.value}, "saved": True}, block="label_status")
    return _see_other(f"/s/{study.slug}/plans/{assignment.id}?step={step}#step-{step}")


@router.post("/s/{slug}/plans/{assignment_id}")
async def submit_plan(request: Request, study: StudyDep, participant: ParticipantFormDep,
                      assignment: AssignmentDep, session: SessionDep) -> Response:
    form = await request.form()
    fields = {k: v for k, v in form.multi_items() if isinstance(v, str)}
    if len(fields) != len({k for k, _ in form.multi_items()}):
        raise InvalidInput("Each action takes exactly one label.")
    _check_plan_key(assignment, fields.get("plan", ""))
    labels = flow.parse_plan_labels(fields, len(assignment.plan.steps))
    now = utcnow()
    run_write(session, lambda s: flow.submit_plan(s, participant, assignment, labels, now))
    return _see_other(current_url(session, study, participant))


# --- questionnaire and completion --------------------------------------------------------------


@router.get("/s/{slug}/questionnaire")
def questionnaire(request: Request, study: StudyDep, participant: ParticipantDep, session: SessionDep,
                  settings: SettingsDep) -> Response:
    if participant.stage != "questionnaire":
        return _see_other(current_url(session, study, participant))
    version = _version(session, participant)
    return _page(request, settings, participant, "questionnaire.html",
                 {"study": study, "version": version, "questions": version.questionnaire,
                  "progress": _progress(session, participant)})


@router.post("/s/{slug}/questionnaire")
async def answer_questionnaire(request: Request, study: StudyDep, participant: ParticipantFormDep,
                               session: SessionDep) -> Response:
    form = await request.form()
    keys = [k for k, _ in form.multi_items()]
    if len(keys) != len(set(keys)):
        raise InvalidInput("Each question takes exactly one answer.")
    version = _version(session, participant)
    answers = flow.parse_answers({k: v for k, v in form.items() if isinstance(v, str)}, version.questionnaire)
    now = utcnow()
    run_write(session, lambda s: flow.submit_questionnaire(s, participant, answers, now))
    return _see_other(current_url(session, study, participant))


def redirect_url(version: StudyVersion, code: str | None) -> str | None:
    """The study's redirect URL, with `{code}` replaced by the completion code when present."""
    url = version.settings.get("redirect_url")
    if not url:
        return None
    return str(url).replace("{code}", code or "")


@router.get("/s/{slug}/done")
def done(request: Request, study: StudyDep, participant: ParticipantDep, session: SessionDep,
         settings: SettingsDep) -> Response:
    if participant.stage != "completed":
        return _see_other(current_url(session, study, participant))
    version = _version(session, participant)
    return _page(request, settings, participant, "done.html", {
        "study": study, "version": version, "code": participant.completion_code,
        "redirect": redirect_url(version, participant.completion_code),
    })


@router.get("/s/{slug}/full")
def no_places(request: Request, study: StudyDep, participant: ParticipantDep, session: SessionDep) -> Response:
    if participant.stage != "no_places":
        return _see_other(current_url(session, study, participant))
    return render(request, "message.html", {
        "title": "No places left", "message": "Every plan of this study already has all the participants it "
        "needs, so there is nothing left to label. Nothing was recorded for you. If you came from Prolific, "
        "please return the study there. Thank you!"})

