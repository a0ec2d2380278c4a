"""Exporting labels as LABELS.csv that the learning pipeline accepts, and the answers."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from fastapi.testclient import TestClient
from sqlalchemy import select
from sqlalchemy.orm import Session
from webtest_support import Walker

from app.config import Settings
from app.db import make_engine, make_session_factory, run_write
from app.models import Study
from app.services.export import export_study
from app.services.importer import import_package, load_package
from planner.features import parse_labels, plan_scores

CAR = Path(__file__).resolve().parents[2] / "studies" / "car"


def test_exported_labels_feed_the_learning_pipeline(settings: Settings, client: TestClient) -> None:
    package = load_package(CAR)
    engine = make_engine(settings)
    with make_session_factory(engine)() as session:
        run_write(session, lambda s: import_package(s, package))
    for pid in ("export-a", "export-b"):
        assert Walker(TestClient(client.app, follow_redirects=False), slug="car", pid=pid).complete().url.path == "/s/car/done"
    # A third participant who leaves after consenting and starting contributes no sample.
    leaver = Walker(TestClient(client.app, follow_redirects=False), slug="car", pid="export-leaver")
    leaver.follow(leaver.consent())
    leaver.start()
    with Session(engine) as s:
        result = export_study(s, s.scalar(select(Study)))
    engine.dispose()
    rows = parse_labels(result.labels_csv, "LABELS.csv")
    scores = plan_scores(rows, package.plans)
    assert {participant for _, participant in scores} == {"export-a", "export-b"}
    assert len(scores) == 16 and all(score == 1.0 for score, _ in scores.values())
    assert result.label_rows == len(rows) == sum(n for _, n in scores.values())
    answers = list(csv.DictReader(io.StringIO(result.answers_csv)))
    assert len(answers) == 16 and {a["question"] for a in answers} == {q.id for q in package.questionnaire}
    extra = next(csv.DictReader(io.StringIO(result.labels_csv)))
    assert extra["phase"] == "train" and extra["assignment_status"] == "completed" and extra["shown_at"]
