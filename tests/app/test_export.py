"""Exporting labels as labels.csv that the learning pipeline accepts, and the answers."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from fastapi.testclient import TestClient
from webtest_support import Walker

from app.config import Settings
from app.db import make_engine, make_session_factory, run_write
from app.models import utcnow
from app.services.export import ExportOptions, build_export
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
    with make_session_factory(engine)() as s:
        result = build_export(s, slug="car", options=ExportOptions(), now=utcnow())
    engine.dispose()
    labels_csv = result.files["labels.csv"].decode()
    rows = parse_labels(labels_csv, "labels.csv")
    scores = plan_scores(rows, package.plans)
    people = list(csv.DictReader(io.StringIO(result.files["participants.csv"].decode())))
    finished = {p["participant"] for p in people if p["stage"] == "completed"}
    assert {participant for _, participant in scores} == finished and len(finished) == 2 and len(people) == 3
    assert len(scores) == 16 and all(score == 1.0 for score, _ in scores.values())
    assert result.rows["labels.csv"] == len(rows) == sum(n for _, n in scores.values())
    answers = list(csv.DictReader(io.StringIO(result.files["answers.csv"].decode())))
    assert len(answers) == 16 and {a["question"] for a in answers} == {q.id for q in package.questionnaire}
    extra = next(csv.DictReader(io.StringIO(labels_csv)))
    assert extra["phase"] == "train" and extra["assignment_status"] == "completed" and extra["shown_at"]
