"""`explicable features`, `explicable train`, `explicable simulate-labels`: the learning pipeline.

LABELS.csv (per-action labels) -> FEATURES.csv (one row per plan and participant) -> MODEL (a
folder `search` takes). The column definitions are in the README ("Data files"). Planner modules
(and scikit-learn) are imported inside the commands so that `explicable --help` stays cheap.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from app.cli import cli
from app.cli.errors import EXIT_NEGATIVE, EXIT_TIMEOUT, fail, one_line, print_json, reports_planner_errors
from app.cli.options import JsonOption

if TYPE_CHECKING:
    from planner.pddl.model import Domain

_HUMAN_HELP = ("The current M_H (PDDL) to compute features against, e.g. the versioned M_H the "
               "questionnaire produced; default the study's human.pddl.")


_REFERENCE_HELP = ("Compute against the M_H the study's published answers imply (its questionnaire's "
                   "reference tallies at the study's threshold) instead of the base human.pddl.")
_SAVE_HELP = ("Write the M_H used, as PDDL, to this file: give it to `explicable search --human` so "
              "its hash matches the model's.")


def _current_human(study: Any, path: Path | None, reference: bool,
                   save: Path | None, version: int | None = None) -> tuple[Domain | None, str | None]:
    """The M_H to compute against (None, None: the study's base human.pddl) and its text."""
    if sum((path is not None, reference, version is not None)) > 1:
        fail("--human, --human-version and --reference-answers are exclusive: give one M_H")
    domain, text = _human(path) if version is None else _stored_human(study.slug, version)
    if reference:
        from planner.pddl.printer import print_domain
        from planner.study import reference_human

        domain, _kept = reference_human(study)
        text = print_domain(domain)
    if save is not None:
        try:
            save.write_text(study.human_text if text is None else text, encoding="utf-8")
        except OSError as exc:
            fail(f"{save}: cannot write ({exc.strerror})")
    return domain, text


def _human(path: Path | None) -> tuple[Domain | None, str | None]:
    if path is None:
        return None, None
    from planner.pddl import parse_domain

    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        fail(f"{path}: cannot read ({exc.strerror})")
    return parse_domain(text, str(path)), text


def _stored_human(slug: str, number: int) -> tuple[Domain, str]:
    """Human-model version NUMBER of study SLUG, from DATABASE_URL's database."""
    from app.cli.database import database_session
    from app.errors import NotFound
    from app.services.human_models import get_version
    from planner.pddl import parse_domain

    with database_session() as session:
        try:
            version = get_version(session, slug=slug, number=number)
        except NotFound as error:
            fail(error.message)
    return parse_domain(version.pddl, f"{slug} human-model version {number}"), version.pddl


def _labels_of_phase(path: Path, phase: str | None) -> str:
    """LABELS.csv's text, with only `phase`'s rows when the file has a phase column.

    Labels of the training and the test phase answer different questions (the test phase labels
    plans made from the trained model); mixing them silently would bias both, so a file holding
    both is refused unless --phase says which to use.
    """
    import csv
    import io

    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        fail(f"{path}: cannot read ({exc.strerror})")
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames is None or "phase" not in reader.fieldnames:
        if phase is not None:
            fail(f"{path}: has no phase column, so --phase cannot choose; leave --phase out")
        return text
    records = list(reader)
    phases = sorted({r["phase"] for r in records})
    if phase is None:
        if len(phases) > 1:
            fail(f"{path}: holds labels of the {' and '.join(phases)} phases; choose one with --phase")
        return text
    if phase not in phases:
        fail(f"{path}: has no labels of the {phase} phase (it has {', '.join(phases) or 'none'})")
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=reader.fieldnames, lineterminator="\n")
    writer.writeheader()
    writer.writerows(r for r in records if r["phase"] == phase)
    return out.getvalue()


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


@cli.command("features")
@reports_planner_errors
def features_command(
    study: Annotated[Path, typer.Argument(help="The study package folder (e.g. studies/car).")],
    labels: Annotated[Path, typer.Argument(help="LABELS.csv: problem, plan_id, participant, step, "
                                                "action, label.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="FEATURES.csv to write.")],
    human: Annotated[Path | None, typer.Option("--human", help=_HUMAN_HELP)] = None,
    reference_answers: Annotated[bool, typer.Option("--reference-answers", help=_REFERENCE_HELP)] = False,
    human_version: Annotated[int | None, typer.Option(
        "--human-version", min=1, help="Compute against this approved human-model version of the study, "
                                       "read from DATABASE_URL's database.")] = None,
    phase: Annotated[str | None, typer.Option(
        "--phase", help="Use only this phase's labels (train or test); required when LABELS.csv holds both.")] = None,
    save_human: Annotated[Path | None, typer.Option("--save-human", help=_SAVE_HELP)] = None,
    limit: Annotated[int, typer.Option("--limit", min=1, help="At most this many expected plans a "
                                                               "problem.")] = 1000,
    time_limit: Annotated[float | None, typer.Option(
        "--time-limit", min=0.0, help="Seconds allowed per problem for enumerating E(P_H).")] = None,
    json_output: JsonOption = False,
) -> None:
    """Compute (dA, dC, dS) and the score of every labelled (plan, participant) pair."""
    from planner.distances import NoExpectedPlanError
    from planner.features import FeaturesTimeout, build_features, parse_labels, write_features
    from planner.study import load_study

    if phase is not None and phase not in ("train", "test"):
        fail(f"--phase must be train or test, not {phase!r}")
    loaded = load_study(study)
    human_domain, human_text = _current_human(loaded, human, reference_answers, save_human, human_version)
    rows_in = parse_labels(_labels_of_phase(labels, phase), str(labels))
    try:
        rows = build_features(loaded, rows_in, human=human_domain, human_text=human_text, limit=limit,
                              time_limit=time_limit, source=str(labels))
    except FeaturesTimeout as exc:
        fail(exc, EXIT_TIMEOUT)
    except NoExpectedPlanError as exc:
        fail(exc, EXIT_NEGATIVE)
    write_features(rows, output)
    plans: dict[str, dict[str, Any]] = {}
    for r in rows:
        p = plans.setdefault(r.plan_id, {
            "plan_id": r.plan_id, "problem": r.problem, "action": r.action, "causal_link": r.causal_link,
            "state_sequence": r.state_sequence, "composite": r.composite, "scores": [],
            "expected_plans": r.expected_plans, "expected_complete": r.expected_complete})
        p["scores"].append(r.score)
    summary = [p | {"score": sum(p["scores"]) / len(p["scores"]), "participants": len(p["scores"])}
               for p in plans.values()]
    for p in summary:
        del p["scores"]
    digest = rows[0].human_model_hash if rows else None
    incomplete = sorted({r.problem for r in rows if not r.expected_complete})
    if incomplete:
        typer.echo(one_line(f"warning: E(P_H) was cut at --limit {limit} (or by time) on "
                            f"{', '.join(incomplete)}"), err=True)
    if json_output:
        print_json({"output": str(output), "rows": len(rows), "plans": summary,
                    "problems": len({r.problem for r in rows}), "human_model_hash": digest,
                    "human_version": human_version, "phase": phase,
                    "features_version": rows[0].features_version if rows else None,
                    "incomplete_problems": incomplete})
        return
    typer.echo(f"{'plan':<36} {'dA':>7} {'dC':>7} {'dS':>7} {'score':>7} {'n':>3}")
    for p in summary:
        typer.echo(f"{p['plan_id']:<36} {p['action']:7.4f} {p['causal_link']:7.4f} "
                   f"{p['state_sequence']:7.4f} {p['score']:7.4f} {p['participants']:3d}")
    typer.echo(f"{len(rows)} row(s) from {len(summary)} plan(s) written to {output} "
               f"(M_H {f'human-model version {human_version}, ' if human_version else ''}"
               f"sha256 {digest[:12] if digest else '-'}...)")


@cli.command("train")
@reports_planner_errors
def train_command(
    features: Annotated[Path, typer.Argument(help="FEATURES.csv (problem, action, causal_link, "
                                                  "state_sequence, score at least).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="MODEL folder to write.")],
    folds: Annotated[int, typer.Option("--folds", min=2, help="Held-out folds by problem (at most "
                                                               "the number of problems).")] = 5,
    seed: Annotated[int, typer.Option("--seed", help="random_state of every estimator.")] = 0,
    jobs: Annotated[int, typer.Option("--jobs", min=1, help="Parallel grid-search fits.")] = 1,
    force: Annotated[bool, typer.Option("--force", help="Replace an existing MODEL folder.")] = False,
    json_output: JsonOption = False,
) -> None:
    """Compare Ridge, AdaBoost, DecisionTree and RandomForest; keep the best held-out R^2."""
    from planner.features import read_features
    from planner.learning import (
        FEATURES_VERSION,
        ModelTargetExists,
        check_model_target,
        make_metadata,
        save_model,
        train,
        training_set_hash,
    )

    table = read_features(features)
    if table.features_version != FEATURES_VERSION:
        fail(f"{features}: features_version {table.features_version}, this platform computes "
             f"{FEATURES_VERSION}: recompute them with `explicable features`")
    try:
        check_model_target(output, overwrite=force)
    except ModelTargetExists as exc:
        fail(f"{exc.folder}: folder exists and is not empty (use --force to replace a model)")
    report = train(table.X, table.y, table.groups, folds=folds, seed=seed, n_jobs=jobs)
    metadata = make_metadata(report, training_hash=training_set_hash(table.X, table.y, table.groups),
                             human_hash=table.human_model_hash, features_version=table.features_version)
    save_model(output, report.estimator, metadata, overwrite=force)
    if table.human_model_hash is None:
        typer.echo(f"warning: {features} names no M_H (no human_model_hash column): the model will be "
                   "used with any M_H, with a warning", err=True)
    if json_output:
        print_json({
            "chosen": report.chosen,
            "scores": {s.algorithm: {"fit_r2": s.fit_r2, "heldout_r2": s.heldout_r2,
                                     "heldout_fold_r2": [_finite(v) for v in s.heldout_fold_r2],
                                     "params": s.params} for s in report.scores},
            "model": str(output), "folds": report.folds, "samples": report.n_samples,
            "problems": report.n_groups, "seed": seed, "human_model_hash": table.human_model_hash,
            "training_set_hash": metadata.training_set_hash, "features_version": metadata.features_version,
        })
        return
    typer.echo(f"{'algorithm':<15} {'fit R^2':>8} {'held-out R^2':>13}  best parameters")
    for s in report.scores:
        params = ", ".join(f"{k}={v}" for k, v in s.params.items())
        mark = "*" if s.algorithm == report.chosen else " "
        typer.echo(f"{s.algorithm:<14}{mark} {s.fit_r2:8.4f} {s.heldout_r2:13.4f}  {params}")
    typer.echo(f"kept {report.chosen} (best held-out R^2; {report.folds} folds by problem, "
               f"{report.n_samples} samples, {report.n_groups} problems); model written to {output}")


@cli.command("simulate-labels")
@reports_planner_errors
def simulate_labels_command(
    study: Annotated[Path, typer.Argument(help="The study package folder (e.g. studies/car).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="LABELS.csv to write.")],
    participants: Annotated[int, typer.Option("--participants", min=1, help="Simulated participants, "
                                                                            "each labels every plan.")] = 4,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the label noise.")] = 0,
    noise: Annotated[float, typer.Option("--noise", min=0.0, max=1.0,
                                         help="Probability of flipping each label.")] = 0.1,
    split: Annotated[str, typer.Option("--split", help="Plans of the 'train', 'test' or 'all' "
                                                       "problems.")] = "train",
    criterion: Annotated[str, typer.Option(
        "--criterion", help="'expected': a step is explicable when its action is in the distance-"
                            "minimizing expected plan and M_H allows it there; 'optimal': when it "
                            "starts a cost-optimal M_H continuation.")] = "expected",
    human: Annotated[Path | None, typer.Option("--human", help=_HUMAN_HELP)] = None,
    reference_answers: Annotated[bool, typer.Option("--reference-answers", help=_REFERENCE_HELP)] = False,
    limit: Annotated[int, typer.Option("--limit", min=1, help="At most this many expected plans a "
                                                               "problem.")] = 1000,
    json_output: JsonOption = False,
) -> None:
    """Write LABELS.csv from simulated participants (seeded, reproducible; see planner/synthetic.py)."""
    from planner.distances import NoExpectedPlanError
    from planner.features import FeaturesTimeout, write_labels
    from planner.study import load_study
    from planner.synthetic import simulate_labels

    if split not in ("train", "test", "all"):
        fail(f"--split: expected 'train', 'test' or 'all', got '{split}'")
    if criterion not in ("expected", "optimal"):
        fail(f"--criterion: expected 'expected' or 'optimal', got '{criterion}'")
    loaded = load_study(study)
    human_domain, _ = _current_human(loaded, human, reference_answers, None)
    try:
        rows = simulate_labels(loaded, participants=participants, seed=seed, noise=noise,
                               split=split, human=human_domain, limit=limit,  # type: ignore[arg-type]
                               criterion=criterion)  # type: ignore[arg-type]
    except FeaturesTimeout as exc:
        fail(exc, EXIT_TIMEOUT)
    except NoExpectedPlanError as exc:
        fail(exc, EXIT_NEGATIVE)
    if not rows:
        fail(f"{study}: no candidate plans on the {split} problems to label", EXIT_NEGATIVE)
    write_labels(rows, output)
    plans = len({r.plan_id for r in rows})
    explicable = sum(r.label for r in rows)
    if json_output:
        print_json({"output": str(output), "rows": len(rows), "plans": plans, "participants": participants,
                    "seed": seed, "noise": noise, "split": split, "criterion": criterion,
                    "explicable_fraction": explicable / len(rows)})
        return
    typer.echo(f"{len(rows)} label(s) of {plans} plan(s) by {participants} simulated participant(s) "
               f"written to {output} ({explicable / len(rows):.1%} explicable)")
