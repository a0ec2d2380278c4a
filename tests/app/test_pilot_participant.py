"""Simulated participants take part through the study's own pages, and what they did is stored."""

from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.config import Settings
from app.db import make_engine, make_session_factory, run_write
from app.models import Assignment, Label, Participant, Plan, QuestionnaireAnswer
from app.pilot.browser import FormBrowser
from app.pilot.participant import take_part
from app.services.importer import import_package, load_package
from planner.simulated_participants import TrueModel, population
from planner.study import reference_human

CAR = Path(__file__).resolve().parents[2] / "studies" / "car"


def test_simulated_participants_walk_the_car_study_and_the_database_holds_what_they_did(
        settings: Settings, client: TestClient) -> None:
    car = load_package(CAR)
    engine = make_engine(settings)
    with make_session_factory(engine)() as session:
        run_write(session, lambda s: import_package(s, car))
    truth, _ = reference_human(car)
    model = TrueModel.of("reference", truth, robot=car.robot, base=car.human, mapping=car.mapping,
                         questions=car.questionnaire)
    problems = [p.problem for p in car.problems]
    outcomes = []
    for who in population([(model, 1.0)], 2, noise=0.0, seed=5):
        with TestClient(client.app) as http:
            outcomes.append(take_part(FormBrowser(http), slug="car", who=who, problems=problems,
                                      pid=f"pilot-{who.number}", dwell=(0.0, 0.001)))
    by_key = {p.id: p for p in car.plans}
    problem_of = {p.name: p.problem for p in car.problems}
    with Session(engine) as s:
        for outcome in outcomes:
            assert outcome.stage == "completed" and len(outcome.labels) == car.settings.plans_per_participant
            participant = s.scalar(select(Participant).where(Participant.external_id == outcome.pid))
            assert participant.completion_code == outcome.completion_code
            stored = {}
            for assignment in s.scalars(select(Assignment).where(Assignment.participant_id == participant.id)):
                key = s.get(Plan, assignment.plan_id).key
                stored[key] = [label.value for label in s.scalars(
                    select(Label).where(Label.assignment_id == assignment.id).order_by(Label.step))]
            assert stored == outcome.labels
            for key, labels in stored.items():  # noise 0: exactly the rational observer's labels
                plan = by_key[key]
                assert labels == model.judge(problem_of[plan.problem], plan.steps)
            answers = {a.question_id: a.value for a in s.scalars(
                select(QuestionnaireAnswer).where(QuestionnaireAnswer.participant_id == participant.id))}
            assert answers == outcome.answers
            assert {q: v for q, v in answers.items() if model.answers[q]} == \
                {q: v for q, v in model.answers.items() if v is not None}
    engine.dispose()

