"""Retraining as a job on the car study: a signed model version with its R^2 table, refused when
tampered with; generation's parameters need an approved version. (Generation, publishing and
the results run end to end in test_loop_http.py.)"""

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


def test_generate_needs_an_approved_model_version(car) -> None:  # type: ignore[no-untyped-def]
    _settings, factory = car
    with factory() as session:
        with pytest.raises(Exception, match="no approved model version"):
            generation.parameters(session, study="car")
        stored = load_stored(session, "car")
        approve_model(session, study_id=stored.study_id, number=1, approved_by="admin@example.org")
        params = generation.parameters(session, study="car", time_limit=20)
    assert params["model_version"] == 1 and params["tolerance"] == 0.01 and params["human_version"] is None


def _package(factory: sessionmaker[Session]):  # type: ignore[no-untyped-def]
    with factory() as session:
        return load_stored(session, "car").package



def test_cancelling_a_generation_stops_its_search_within_two_seconds_and_keeps_the_candidates(car) -> None:  # type: ignore[no-untyped-def]
    import threading
    import time

    from jobs_support import wait_for

    from app.jobs.runner import execute_task
    from app.models import JobTask
    from app.services.jobs import cancel_job

    settings, factory = car
    with factory() as session:
        trained = list_models(session, study_id=load_stored(session, "car").study_id)
    if not trained:  # run alone (-k): train the model the other tests share
        _run(settings, factory, "retrain", retraining.parameters(study="car", algorithm="decision_tree"))
    with factory() as session:
        params = generation.parameters(session, study="car", model_version=1, time_limit=120, margin=8,
                                       max_solutions=10**8, fast_downward=False)
        job = start_job(session, settings, kind="generate", parameters=params, backend="worker")
    task = next(t for t in job.tasks if t.key == "park-left-3")
    with factory() as session:
        task_id = session.query(JobTask.id).filter_by(job_id=job.id, key="park-left-3").scalar()
    runner = threading.Thread(target=execute_task, args=(factory, task_id), kwargs={"worker": "test:2"})
    runner.start()

    def searching() -> bool:
        with factory() as session:
            return "score" in get_job(session, job_id=job.id).tasks[job.tasks.index(task)].progress_text

    wait_for(searching, timeout=60, what="the search to report a candidate")
    asked = time.monotonic()
    with factory() as session:
        cancel_job(session, job_id=job.id)
    runner.join(15)
    assert not runner.is_alive() and time.monotonic() - asked < 2.5
    with factory() as session:
        done = get_job(session, job_id=job.id)
        partial = generation.problem_results(session, job_id=job.id)["park-left-3"]
    assert done.status == "cancelled"
    assert partial.status == "cancelled" and partial.solutions >= 1 and partial.pick is not None
    assert done.result["problems"]["park-left-3"]["pick"] is not None  # type: ignore[index]
