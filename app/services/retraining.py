"""The retraining job: features of a phase's labels against a human-model version, the model
selection of `explicable train` (or one algorithm), and the result stored as a model version.

Parameters: `study` (slug), `phase` ("train"), `human_version` (None: the latest approved),
`algorithm` (None: keep the best held-out R^2, as `train` does), `folds`, `seed`. One task.
The result: the R^2 table of every algorithm compared, samples in all and per problem, and the
predicted-against-observed pairs (fitted model on its training samples) the page plots.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from typing import Any

from sqlalchemy.orm import Session

from app.jobs.context import JobCancelled, TaskContext
from app.jobs.registry import JobKind, register
from app.services.human_source import resolve
from app.services.model_versions import store_model
from app.services.phase_labels import phase_labels
from app.services.study_package import load_stored
from planner.errors import PlannerError

KIND = "retrain"


def parameters(*, study: str, phase: str = "train", human_version: int | None = None,
               algorithm: str | None = None, folds: int = 5, seed: int = 0) -> dict[str, Any]:
    """The job's parameters, checked (a wrong algorithm fails here, not in a worker)."""
    from planner.learning import ALGORITHMS

    if algorithm is not None and algorithm not in ALGORITHMS:
        raise PlannerError(f"unknown algorithm '{algorithm}'; choose from {', '.join(ALGORITHMS)}")
    if phase not in ("train", "test"):
        raise PlannerError(f"phase must be train or test, not '{phase}'")
    return {"study": study, "phase": phase, "human_version": human_version, "algorithm": algorithm,
            "folds": folds, "seed": seed}


def _split(session: Session, params: dict[str, Any]) -> list[str]:
    stored = load_stored(session, params["study"])
    if not phase_labels(session, version_id=stored.version_id, phase=params["phase"]):
        raise PlannerError(f"study '{params['study']}' has no submitted {params['phase']}-phase labels yet")
    return ["model"]


def _run(ctx: TaskContext, params: dict[str, Any], _key: str) -> dict[str, Any]:
    from planner.features import build_features
    from planner.learning import ALGORITHMS, make_metadata, train, training_set_hash
    from planner.pddl import parse_domain

    ctx.progress(0.02, "reading labels")
    with ctx.session_factory() as session:
        stored = load_stored(session, params["study"])
        human = resolve(session, study_id=stored.study_id, base_text=stored.package.human_text,
                        number=params.get("human_version"))
        labels = phase_labels(session, version_id=stored.version_id, phase=params["phase"])
    ctx.log(f"{len(labels)} labels of the {params['phase']} phase, M_H = {human.label}")
    ctx.progress(0.1, f"features of {len(labels)} labels against {human.label}")
    domain = parse_domain(human.text, human.label)
    with ctx.interruptible():
        rows = build_features(stored.package, labels, human=domain, human_text=human.text, unsolvable="skip")
    skipped = sorted({r.problem for r in labels} - {r.problem for r in rows})
    for name in skipped:
        ctx.log(f"warning: {name} left out: {human.label} has no plan for it (proved unsolvable), so its labels "
                "have no expected plan to be measured against; check the answers that made it so")
    if not rows:
        raise PlannerError(f"{human.label} has no plan for any labelled problem ({', '.join(skipped)}): "
                           "nothing to train on")
    X = [(r.action, r.causal_link, r.state_sequence) for r in rows]
    y = [r.score for r in rows]
    groups = [r.problem for r in rows]
    algorithms = (params["algorithm"],) if params.get("algorithm") else ALGORITHMS
    ctx.progress(0.35, f"training {', '.join(algorithms)} on {len(rows)} samples")
    try:
        with ctx.interruptible():
            report = train(X, y, groups, folds=int(params.get("folds", 5)), seed=int(params.get("seed", 0)),
                           algorithms=algorithms)
    except JobCancelled:
        return {"cancelled": True, "samples": len(rows)}
    metadata = make_metadata(report, training_hash=training_set_hash(X, y, groups),
                             human_hash=rows[0].human_model_hash if rows else None)
    predicted = [float(v) for v in report.estimator.predict(X)]
    summary = {
        "chosen": report.chosen, "folds": report.folds, "samples": report.n_samples, "problems": report.n_groups,
        "scores": [{"algorithm": s.algorithm, "fit_r2": s.fit_r2, "heldout_r2": s.heldout_r2,
                    "params": s.params} for s in report.scores],
        "per_problem": dict(sorted(Counter(groups).items())),
        "points": [{"problem": r.problem, "plan_id": r.plan_id, "observed": r.score, "predicted": p}
                   for r, p in zip(rows, predicted)],
        "human_version": human.number, "phase": params["phase"], "skipped_problems": skipped,
    }
    ctx.progress(0.95, "storing the model version")
    with ctx.session_factory() as session:
        version = store_model(session, study_id=stored.study_id, estimator=report.estimator, metadata=metadata,
                              phase=params["phase"], human_version=human.number, report=summary,
                              job_id=ctx.job_id)
    ctx.log(f"model version {version.number}: {report.chosen}, held-out R^2 "
            f"{report.score(report.chosen).heldout_r2:.3f}")
    return summary | {"model_version": version.number}


def _conclude(_factory: Any, _params: dict[str, Any], results: Mapping[str, dict[str, Any]],
              outcome: str) -> dict[str, Any]:
    return dict(results.get("model", {})) | {"outcome": outcome}


RETRAIN = register(JobKind(KIND, "Retrain the explicability model", _split, _run, _conclude))
