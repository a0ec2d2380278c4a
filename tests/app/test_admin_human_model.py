"""From the answers stored in the database to an approved human-model version, and the export.

Twenty participants of the car study answer as the paper's Table 1 counts; the aggregation over
the database then keeps q1, q2, q4, q5, q6, q8 and drops q3, q7, its M_H is exactly the one the
published reference tally gives, the diff shows the paper's two edits, an approval stores an
immutable version with its provenance, and the export reads back equal to the database.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import pytest
from admin_support import (
    car_database,
    car_package,
    create_account,
    form_token,
    import_car,
    logged_in,
    table1_answers,
    take_part,
)
from fastapi.testclient import TestClient
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.config import Settings
from app.db import make_engine, make_session_factory
from app.errors import Conflict
from app.models import Assignment, HumanModelVersion, Label, Participant, QuestionnaireAnswer, utcnow
from app.services import human_models
from app.services.export import TABLES, ExportOptions, build_export, reader
from planner.features import parse_labels, plan_scores
from planner.pddl.printer import print_domain
from planner.study import reference_human

KEPT = ("q1", "q2", "q4", "q5", "q6", "q8")


@pytest.fixture
def answered(settings: Settings, client: TestClient) -> Any:
    """The car study (one plan per participant) after twenty participants, PID00 to PID19,
    labelled every action explicable and answered as Table 1."""
    return car_database(settings.database_url, answered=True)


def session_of(settings: Settings) -> tuple[Any, Session]:
    engine = make_engine(settings)
    return engine, make_session_factory(engine)()


def test_aggregating_the_stored_answers_gives_table_1_and_the_reference_model(settings: Settings,
                                                                              answered: Any) -> None:
    engine, session = session_of(settings)
    with session:
        proposal = human_models.propose(session, slug="car")
    engine.dispose()
    assert proposal.kept == KEPT and proposal.dropped == ("q3", "q7")
    assert (proposal.participants_counted, proposal.answers_counted) == (20, 160)
    assert {q.id: {o.value: o.count for o in q.options} for q in proposal.questions} == \
        {qid: dict(t) for qid, t in answered.reference_tally.items()}
    q8 = next(q for q in proposal.questions if q.id == "q8")
    assert q8.winner == "turn-taking" and [o.share for o in q8.options] == [0.25, 0.75]
    reference, kept = reference_human(answered)
    assert kept == KEPT and proposal.pddl == print_domain(reference)
    summary = proposal.diff_base.summary_lines()
    # The paper's two edits: question 1's lane-centre preconditions, question 8's one general wait.
    for literal in ("(not (squeezingleft ?x))", "(not (squeezingleft2 ?x))", "(not (squeezingright ?x))",
                    "(not (squeezingright2 ?x))"):
        assert f"accelerate: + precondition {literal}" in summary
        assert f"slowdown: + precondition {literal}" in summary
    assert {"- action waitatstopsign1", "- action waitatstopsign2", "- action waitatstopsign3",
            "+ action waitatstopsign"} <= set(summary)
    assert "atstopsignleft: - precondition (waiting3 ?x)" in summary
    assert "(leftlighton ?x)" not in " ".join(x for x in summary if "leftsqueeze1: + effect" in x), "q3 dropped"
    assert proposal.current_version is None and proposal.diff_current is None


def test_approval_stores_an_immutable_version_with_its_provenance(settings: Settings, answered: Any,
                                                                 client: TestClient) -> None:
    create_account(settings, "admin@example.org", "admin")
    admin = logged_in(client.app, "admin@example.org")
    page = admin.get("/admin/studies/car/human-model").text
    sha = page.split('name="reviewed" value="')[1].split('"')[0]
    response = admin.post("/admin/studies/car/human-model", data={"csrf": form_token(admin), "reviewed": sha})
    assert response.status_code == 303 and response.headers["location"] == "/admin/studies/car/human-models/1"
    engine, session = session_of(settings)
    with session:
        row = session.scalar(select(HumanModelVersion))
        assert (row.number, row.parent_id, row.kept, row.dropped, row.threshold) == (1, None, list(KEPT),
                                                                                    ["q3", "q7"], 0.7)
        assert (row.answers_counted, row.participants_counted, row.approved_by) == (160, 20, "admin@example.org")
        assert row.winners["q8"] == "turn-taking" and row.tallies["q1"] == {"yes": 16, "no": 4}
        assert row.sha256 == hashlib.sha256(row.pddl.encode()).hexdigest() == sha
        stored_pddl = row.pddl
        row.kept = ["q1"]
        with pytest.raises(ValueError, match="immutable"):
            session.flush()
        session.rollback()
        session.delete(session.scalar(select(HumanModelVersion)))
        with pytest.raises(ValueError, match="immutable"):
            session.flush()
        session.rollback()
        # Approving the same model again is refused: nothing new.
        with pytest.raises(Conflict, match="identical to human-model version 1"):
            human_models.approve_proposal(session, slug="car", reviewed_sha256=None, approver=None,
                                          approver_name="cli:test")
    engine.dispose()
    pddl = admin.get("/admin/studies/car/human-models/1/pddl")
    assert pddl.text == stored_pddl and "car-human-model-v1.pddl" in pddl.headers["content-disposition"]
    version_page = admin.get("/admin/studies/car/human-models/1").text
    assert 'id="participants-counted">20<' in version_page and "admin@example.org" in version_page


def test_an_approval_of_a_stale_review_is_refused(settings: Settings, answered: Any, client: TestClient) -> None:
    engine, session = session_of(settings)
    with session:
        stale = human_models.propose(session, slug="car").sha256
        # Four more participants want the car extra safe at the four-way stop: 15 of 24 is below
        # 0.7, so q8 is dropped.
        answers = table1_answers(answered, 0)
        assert answers["q8"] == "extra-safe"
        for i in range(4):
            take_part(TestClient(client.app, follow_redirects=False), "car", f"late-{i}", answers)
        with pytest.raises(Conflict, match="changed since"):
            human_models.approve_proposal(session, slug="car", reviewed_sha256=stale, approver=None,
                                          approver_name="cli:test")
        fresh = human_models.propose(session, slug="car")
        assert fresh.dropped == ("q3", "q7", "q8") and fresh.sha256 != stale
        human_models.approve_proposal(session, slug="car", reviewed_sha256=fresh.sha256, approver=None,
                                      approver_name="cli:test")
    engine.dispose()


def _read_zip(data: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        return {name.split("/", 1)[1]: archive.read(name) for name in archive.namelist()}


def _csv_rows(files: dict[str, bytes], name: str) -> list[dict[str, Any]]:
    parse = reader(TABLES[name][1])
    return [parse(r) for r in csv.DictReader(io.StringIO(files[f"{name}.csv"].decode()))]


def test_the_export_reads_back_equal_to_the_database_and_is_reproducible(settings: Settings, answered: Any,
                                                                        client: TestClient) -> None:
    engine, session = session_of(settings)
    with session:
        human_models.approve_proposal(session, slug="car", reviewed_sha256=None, approver=None,
                                      approver_name="cli:test")
    create_account(settings, "researcher@example.org", "researcher")
    researcher = logged_in(client.app, "researcher@example.org")
    response = researcher.get("/admin/studies/car/export")
    assert response.status_code == 200 and response.headers["content-type"] == "application/zip"
    files = _read_zip(response.content)
    assert {"participants.csv", "participants.jsonl", "assignments.csv", "labels.csv", "labels.jsonl",
            "scores.csv", "answers.csv", "answers.jsonl", "human_models.csv", "codebook.csv", "manifest.json",
            "human-models/human-model-v1.pddl"} <= set(files)
    manifest = json.loads(files["manifest.json"])
    for name, meta in manifest["files"].items():
        assert hashlib.sha256(files[name]).hexdigest() == meta["sha256"], name
    # Values equal the database's: labels, answers, participants.
    with session:
        db_labels = sorted((f"P{pid:05d}", step, value, action) for pid, step, value, action in session.execute(
            select(Assignment.participant_id, Label.step, Label.value, Label.action)
            .join(Assignment, Assignment.id == Label.assignment_id)))
        db_answers = sorted((f"P{pid:05d}", q, v) for pid, q, v in session.execute(
            select(QuestionnaireAnswer.participant_id, QuestionnaireAnswer.question_id, QuestionnaireAnswer.value)))
        participants = session.scalars(select(Participant)).all()
    labels = _csv_rows(files, "labels")
    assert sorted((r["participant"], r["step"], r["label"], r["action"]) for r in labels) == db_labels
    assert manifest["files"]["labels.csv"]["rows"] == len(labels) == len(files["labels.jsonl"].splitlines())
    jsonl = [json.loads(line) for line in files["labels.jsonl"].splitlines()]
    assert [{k: r[k] for k in ("participant", "step", "label")} for r in jsonl] == \
        [{k: r[k] for k in ("participant", "step", "label")} for r in labels]
    assert sorted((r["participant"], r["question"], r["answer"]) for r in _csv_rows(files, "answers")) == db_answers
    people = _csv_rows(files, "participants")
    assert len(people) == len(participants) == 20
    assert all(r["phase"] == "train" for name in ("participants", "labels", "scores", "answers", "assignments")
               for r in _csv_rows(files, name)), "every row says its phase"
    assert not any("PID" in files[name].decode() for name in files if name.endswith((".csv", ".jsonl"))), \
        "Prolific ids only when asked for"
    scores = _csv_rows(files, "scores")
    assert len(scores) == 20 and all(r["score"] == 1.0 for r in scores)
    # labels.csv is the input of the learning pipeline.
    assert len(plan_scores(parse_labels(files["labels.csv"].decode()), answered.plans)) == 20
    hm = _csv_rows(files, "human_models")
    assert hm[0]["kept"] == " ".join(KEPT) and hm[0]["tallies"]["q8"] == {"extra-safe": 5, "turn-taking": 15}
    codebook = list(csv.DictReader(io.StringIO(files["codebook.csv"].decode())))
    for name in ("participants", "labels", "scores", "answers", "assignments", "human_models"):
        header = files[f"{name}.csv"].decode().splitlines()[0].split(",")
        assert header == [r["column"] for r in codebook if r["file"] == f"{name}.csv"], name
    # Reproducible: a second export differs only in the manifest's export time.
    with session:
        again = build_export(session, slug="car", options=ExportOptions(), now=utcnow())
    engine.dispose()
    second = _read_zip(again.zip_bytes())
    assert {n: d for n, d in second.items() if n != "manifest.json"} == \
        {n: d for n, d in files.items() if n != "manifest.json"}
    first_manifest, second_manifest = manifest, json.loads(second["manifest.json"])
    first_manifest.pop("exported_at"), second_manifest.pop("exported_at")
    assert first_manifest == second_manifest


def test_prolific_ids_and_phase_filters(settings: Settings, answered: Any) -> None:
    engine, session = session_of(settings)
    with session:
        with_ids = build_export(session, slug="car", options=ExportOptions(prolific_ids=True), now=utcnow())
        test_only = build_export(session, slug="car", options=ExportOptions(phase="test"), now=utcnow())
    engine.dispose()
    people = list(csv.DictReader(io.StringIO(with_ids.files["participants.csv"].decode())))
    assert sorted(r["prolific_pid"] for r in people) == [f"PID{i:02d}" for i in range(20)]
    assert test_only.rows["labels.csv"] == test_only.rows["participants.csv"] == 0
    assert json.loads(test_only.files["manifest.json"])["filters"]["phase"] == "test"


def test_answers_of_another_questionnaire_are_left_out(settings: Settings, answered: Any, tmp_path: Path) -> None:
    """A re-import with a changed questionnaire: earlier answers are reported excluded, not mixed."""
    car_package(tmp_path, plans_per_participant=1)
    copy = tmp_path / "car"
    questionnaire = copy / "questionnaire.toml"
    questionnaire.write_text(questionnaire.read_text().replace("always maintain itself", "keep itself"))
    from app.services.importer import load_package

    import_car(settings, load_package(copy))
    engine, session = session_of(settings)
    with session:
        proposal = human_models.propose(session, slug="car")
        assert (proposal.participants_counted, proposal.participants_excluded) == (0, 20)
        with pytest.raises(Exception, match="No questionnaire answers"):
            human_models.approve_proposal(session, slug="car", reviewed_sha256=None, approver=None,
                                          approver_name="cli:test")
    engine.dispose()
