"""Retraining and generation as jobs on the car study: a signed model version with its R^2
table, then plans for every test problem from the approved model and its own M_H."""

from __future__ import annotations

from pathlib import Path

import pytest
from loop_support import import_study, insert_labels, simulated_rows
from sqlalchemy.orm import Session, sessionmaker

from app.config import Settings
from app.jobs.runner import run_foreground
from app.migrate import upgrade
from app.models import ModelVersion
from app.services import generation, retraining
from app.services.jobs import get_job, start_job
from app.services.model_versions import approve_model, list_models, load_version
from app.services.study_package import load_stored
from planner.grounding import ground
from planner.validate import validate


@pytest.fixture(scope="module")
def car(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    from app.db import make_engine, make_session_factory

    folder: Path = tmp_path_factory.mktemp("loop")
    settings = Settings(environment="test", database_url=f"sqlite:///{folder / 'loop.db'}",
                        secret_key="test-secret-" + "x" * 40)
    upgrade(settings)
    engine = make_engine(settings)
    factory = make_session_factory(engine)
    import_study(factory)
    insert_labels(factory, "car", simulated_rows())
    yield settings, factory
    engine.dispose()


def _run(settings: Settings, factory: sessionmaker[Session], kind: str, params: dict) -> dict:  # type: ignore[type-arg]
    with factory() as session:
        job = start_job(session, settings, kind=kind, parameters=params, backend="foreground")
    status = run_foreground(factory, job.id)
    with factory() as session:
        view = get_job(session, job_id=job.id)
    assert status == "succeeded", view.error
    return view.result or {}


def test_retrain_stores_a_signed_model_version_with_its_r2_table(car) -> None:  # type: ignore[no-untyped-def]
    settings, factory = car
    result = _run(settings, factory, "retrain", retraining.parameters(study="car", algorithm="decision_tree"))
    assert result["model_version"] == 1 and result["chosen"] == "decision_tree"
    assert [s["algorithm"] for s in result["scores"]] == ["decision_tree"]
    assert result["samples"] == sum(result["per_problem"].values()) == len(result["points"])
    assert set(result["per_problem"]) == {p.name for p in _package(factory).problems if p.split == "train"}
    with factory() as session:
        stored = load_stored(session, "car")
        (version,) = list_models(session, study_id=stored.study_id)
        loaded = load_version(session, study_id=stored.study_id, number=1)
        assert version.algorithm == "decision_tree" and version.approved_at is None and version.job_id is not None
        assert loaded.metadata.training_set_hash == version.training_set_hash
        # a tampered pickle is refused before it is unpickled
        row = session.query(ModelVersion).one()
        row.model_bytes = row.model_bytes + b"\x00"
        with pytest.raises(Exception, match="sha256 differs"):
            load_version(session, study_id=stored.study_id, number=1)
        session.rollback()


def test_generate_needs_an_approved_model_then_picks_valid_plans_for_every_test_problem(car) -> None:  # type: ignore[no-untyped-def]
    settings, factory = car
    with factory() as session:
        with pytest.raises(Exception, match="no approved model version"):
            generation.parameters(session, study="car")
        stored = load_stored(session, "car")
        approve_model(session, study_id=stored.study_id, number=1, approved_by="admin@example.org")
        params = generation.parameters(session, study="car", time_limit=20)
    assert params["model_version"] == 1 and params["tolerance"] == 0.01
    result = _run(settings, factory, "generate", params)
    package = _package(factory)
    tests = {p.name: p for p in package.problems if p.split == "test"}
    assert set(result["problems"]) == set(tests)
    differ = 0
    for name, entry in result["problems"].items():
        task = ground(package.robot, tests[name].problem)
        pick, optimal = entry["pick"], entry["optimal"]
        assert validate(task, pick["plan"]).valid, name
        assert pick["score"] >= optimal["score"] - 1e-12, name
        assert entry["max_cost"] >= max(entry["explicable_cost"], entry["optimal_cost"]), name
        differ += not entry["pick_is_optimal"]
    assert differ >= 7  # at least where the explicable plan costs more than the optimal one


def _package(factory: sessionmaker[Session]):  # type: ignore[no-untyped-def]
    with factory() as session:
        return load_stored(session, "car").package


def test_publish_makes_the_test_phase_and_results_match_a_recomputation_from_the_export(car, tmp_path) -> None:  # type: ignore[no-untyped-def]
    import csv
    import random

    from scipy import stats
    from sqlalchemy import select

    from app.models import Plan, Study
    from app.services.publish import PublishError, publish
    from app.services.results import study_results, write_results
    from planner.features import LabelRow

    settings, factory = car
    with factory() as session:
        view = publish(session, slug="car", published_by="admin@example.org")
        study = session.scalar(select(Study).where(Study.slug == "car"))
        assert study is not None and study.current_phase == "test"
        plans = {p.key: p for p in session.scalars(select(Plan).where(Plan.phase == "test"))}
    assert len(view.plans) == 13 and view.plan_count == len(plans) == 26 - view.same_plan
    for roles in view.plans.values():
        assert roles["explicable"] in plans and roles["optimal"] in plans

    rng = random.Random(3)
    rows = []
    for key, plan in plans.items():
        p_yes = 0.9 if "explicable" in key else 0.5
        for person in range(5):
            rows += [LabelRow(key.split(".")[0], key, f"t{person}", i, step, int(rng.random() < p_yes))
                     for i, step in enumerate(plan.steps, start=1)]
    insert_labels(factory, "car", rows, phase="test")
    with factory() as session:
        with pytest.raises(PublishError, match="already has"):
            publish(session, slug="car")
        report = study_results(session, slug="car")
    files = write_results(report, tmp_path / "results")
    assert {f.name for f in files} == {"results.json", "test_scores.svg", "test_costs.svg", "search_curve.svg",
                                       "test_labels.csv"}
    assert all(f.read_text().startswith("<?xml") for f in files if f.suffix == ".svg")

    # independent recomputation from the exported labels
    per: dict[tuple[str, str], list[int]] = {}
    with (tmp_path / "results" / "test_labels.csv").open() as f:
        for r in csv.DictReader(f):
            per.setdefault((r["plan_id"], r["participant"]), []).append(int(r["label"]))
    means = {}
    for (plan_id, _), labels in per.items():
        means.setdefault(plan_id, []).append(sum(labels) / len(labels))
    saved = __import__("json").loads((tmp_path / "results" / "results.json").read_text())
    x, y = [], []
    for row in saved["problems"]:
        for role in ("explicable", "optimal"):
            scores = means[row[role]["plan_id"]]
            assert row[role]["n"] == len(scores) == 5
            assert row[role]["score"] == pytest.approx(sum(scores) / len(scores))
            mean, sem = sum(scores) / len(scores), stats.sem(scores)
            lo, hi = stats.t.interval(0.95, len(scores) - 1, loc=mean, scale=sem) if sem > 0 else (mean, mean)
            assert row[role]["ci95"] == pytest.approx([lo, hi])
        x.append(row["explicable"]["score"])
        y.append(row["optimal"]["score"])
    direct = stats.wilcoxon(x, y, zero_method="wilcox")
    assert saved["wilcoxon"]["statistic"] == pytest.approx(direct.statistic)
    assert saved["wilcoxon"]["p_value"] == pytest.approx(direct.pvalue)
