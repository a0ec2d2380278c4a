"""`explicable study check|import|phase|export|aggregate`: study packages (folders under studies/) and the
studies the platform runs from them.

`check` works on a package alone (no database); `import`, `phase` and `export` open DATABASE_URL's
database through `app.cli.database`, and their reads and writes are services
(`app.services.importer`, `app.services.studies`, `app.services.export`). Planner modules and the
web stack are imported inside the commands so that `explicable --help` stays cheap.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from app.cli import cli
from app.cli.database import database_session, load_settings, redact
from app.cli.errors import EXIT_NEGATIVE, EXIT_OK, EXIT_TIMEOUT, fail, planner_errors, print_json, warn
from app.cli.options import JsonOption

if TYPE_CHECKING:
    from planner.study_check import ProblemCheck

study_app = typer.Typer(
    name="study",
    help="Check and import study packages (robot model, human model, questionnaire, problems); "
         "switch a study's phase; export what participants gave.",
    no_args_is_help=True,
)
cli.add_typer(study_app, name="study")


@study_app.command("check")
def check(
    study: Annotated[Path, typer.Argument(help="The study folder, e.g. studies/car.")],
    base_human: Annotated[bool, typer.Option(
        "--base-human", help="Plan with human.pddl as shipped, ignoring the questionnaire's reference tally.")] = False,
    limit: Annotated[int, typer.Option(help="Cap on the expected plans enumerated per problem.", min=1)] = 1000,
    time_limit: Annotated[float, typer.Option(help="Seconds allowed for each search.", min=0.0)] = 60.0,
    json_output: JsonOption = False,
) -> None:
    """Load a study, validate every shipped plan, and compare optimal and expected plans per problem.

    The human model is human.pddl plus the edits of the answers that the questionnaire's
    reference tally keeps at the study's threshold (the paper's Table 1 for the car study).
    With --json: a list, one object per problem.
    Exit status: 0 ok, 1 a problem is unsolvable, 2 bad input, 3 a search ran out of time.
    """
    from planner.study import load_study, reference_human
    from planner.study_check import check_study, stranding_answers

    with planner_errors():
        loaded = load_study(study)
        if base_human:
            human, kept = loaded.human, ()
        else:
            human, kept = reference_human(loaded)
        rows = check_study(loaded, human, plan_limit=limit, time_limit=time_limit)
        stranded = stranding_answers(loaded)
    for answer in stranded:  # on stderr, so --json's list of rows stays as it is
        typer.echo(f"warning: answer {answer.question}={answer.option} alone leaves {answer.problem} without any "
                   "plan in the human model: retraining leaves that problem's labels out if the answer is kept",
                   err=True)
    if json_output:
        print_json([row.as_json() for row in rows])
    else:
        _print_table(loaded.slug, study, loaded.threshold, kept, base_human or not loaded.reference_tally, rows,
                     len(loaded.plans))
    statuses = {row.status for row in rows}
    raise typer.Exit(EXIT_TIMEOUT if "timeout" in statuses else EXIT_NEGATIVE if "unsolvable" in statuses
                     else EXIT_OK)


@study_app.command("import")
def study_import(
    paths: Annotated[list[Path], typer.Argument(help="Study package folders, e.g. studies/car, or .zip files "
                                                     "of them (checked as the console checks an upload).")],
    if_empty: Annotated[bool, typer.Option(
        "--if-empty", help="Import only into a database with no study yet.")] = False,
    json_output: JsonOption = False,
) -> None:
    """Import study packages into the database: all of them, or none if one is faulty.

    An unchanged package is left as it is; a changed one becomes the study's next version.
    """
    from app.db import run_write
    from app.services.importer import ImportResult, database_has_studies, import_package, load_package
    from planner.errors import PlannerError

    packages = []
    for path in paths:
        if path.is_file() and path.suffix.lower() == ".zip":
            packages.append(_load_zip(path))
            continue
        if not path.is_dir():
            fail(f"{path}: not a study folder (or .zip of one)")
        try:
            packages.append(load_package(path))
        except PlannerError as error:
            fail(error)
    with database_session() as session:
        if if_empty and database_has_studies(session):
            results = [ImportResult(p.slug, "skipped", None, len(p.problems), len(p.plans), str(p.root))
                       for p in packages]
        else:
            try:
                results = run_write(session, lambda s: [import_package(s, p) for p in packages])
            except PlannerError as error:
                fail(error)
    if json_output:
        print_json([r.as_json() for r in results])
        return
    for r in results:
        where = f"version {r.version}" if r.version else "database not empty"
        typer.echo(f"{r.slug}: {r.status} ({where}; {r.problems} problems, {r.plans} plans) from {r.source}")


def _load_zip(path: Path):  # type: ignore[no-untyped-def]
    """A zipped package, unpacked with the console's checks (`app.services.zip_import`)."""
    from app.errors import AppError
    from app.services.zip_import import load_zip

    try:
        with path.open("rb") as stream:
            return load_zip(stream, path.name)
    except AppError as error:
        fail(error.message)
    except OSError as error:
        fail(f"{path}: cannot read ({error.strerror})")


@study_app.command("phase")
def study_phase(
    slug: Annotated[str, typer.Argument(help="The study, as in its link /s/SLUG.")],
    phase: Annotated[str, typer.Argument(help="train (labelling + questionnaire) or test (labelling only).")],
    json_output: JsonOption = False,
) -> None:
    """Set which phase's plans new participants of a study label (existing ones keep theirs)."""
    from app.db import run_write
    from app.errors import InvalidInput, NotFound
    from app.models import utcnow
    from app.services.offer import study_offer
    from app.services.studies import set_phase

    settings = load_settings()
    with database_session(settings) as session:
        try:
            study = run_write(session, lambda s: set_phase(s, slug=slug, phase=phase))
        except InvalidInput as error:
            fail(error.message)
        except NotFound:
            fail(f"{slug}: no such study in {redact(settings.database_url)}")
        offer = study_offer(session, study=study, now=utcnow())
    if json_output:
        print_json({"slug": slug, "phase": phase, "offered": offer.offered,
                    "not_offered_reason": offer.not_offered_reason})
        return
    typer.echo(f"{slug}: new participants now label the {phase} plans")
    if not offer.offered:
        warn(f"{slug} is not offered to newcomers: {offer.not_offered_reason}")


@study_app.command("export")
def study_export(
    slug: Annotated[str, typer.Argument(help="The study, as in its link /s/SLUG.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="A folder to write the files into, or FILE.zip.")],
    phase: Annotated[str | None, typer.Option("--phase", help="Only this phase's participants: train or test.")] = None,
    version: Annotated[int | None, typer.Option("--version", min=1, help="Only participants of this study "
                                                                         "version.")] = None,
    prolific_ids: Annotated[bool, typer.Option(
        "--prolific-ids", help="Add the Prolific ids to participants.csv (they identify people).")] = False,
    include_unsubmitted: Annotated[bool, typer.Option(
        "--include-unsubmitted", help="Also export labels of plans not submitted (abandoned, lapsed).")] = False,
    json_output: JsonOption = False,
) -> None:
    """Export a study's data: participants, assignments, labels, scores, answers, human models.

    Each table as CSV and JSON Lines, with codebook.csv and manifest.json (rows and sha256 per
    file); labels.csv is the input of `explicable features`. Participants are pseudonymous
    (P00001...) unless --prolific-ids. Exporting twice gives the same files but for the export
    time in manifest.json. With --json: the manifest.
    """
    import json

    from app.errors import AppError
    from app.models import utcnow
    from app.services.export import ExportOptions, build_export

    if phase is not None and phase not in ("train", "test"):
        fail(f"--phase must be train or test, not {phase!r}")
    to_zip = output.suffix.lower() == ".zip"
    if not to_zip and output.exists() and (not output.is_dir() or (
            any(output.iterdir()) and not (output / "manifest.json").is_file())):
        fail(f"{output}: exists and is not an export folder; give a new folder or FILE.zip")
    settings = load_settings()
    with database_session(settings) as session:
        try:
            bundle = build_export(session, slug=slug, options=ExportOptions(
                phase=phase, version=version, prolific_ids=prolific_ids, include_unsubmitted=include_unsubmitted),
                now=utcnow())
        except AppError as error:
            fail(f"{error.message} ({redact(settings.database_url)})")
    try:
        if to_zip:
            output.parent.mkdir(parents=True, exist_ok=True)
            output.write_bytes(bundle.zip_bytes())
        else:
            bundle.write_directory(output)
    except OSError as error:
        fail(f"{output}: cannot write ({error.strerror})")
    manifest = json.loads(bundle.files["manifest.json"])
    if json_output:
        print_json(manifest | {"output": str(output)})
        return
    rows = {name: meta["rows"] for name, meta in manifest["files"].items() if name.endswith(".csv")}
    typer.echo(f"{slug}: {rows['participants.csv']} participants, {rows['labels.csv']} labels, "
               f"{rows['scores.csv']} scores, {rows['answers.csv']} answers, {rows['human_models.csv']} "
               f"human-model version(s) -> {output}")


@study_app.command("aggregate")
def study_aggregate(
    slug: Annotated[str, typer.Argument(help="The study, as in its link /s/SLUG.")],
    approve: Annotated[bool, typer.Option(
        "--approve", help="Store the result as the study's next human-model version.")] = False,
    diff: Annotated[bool, typer.Option(
        "--diff", help="Also print the unified PDDL diff against the base M_H.")] = False,
    json_output: JsonOption = False,
) -> None:
    """Aggregate the questionnaire answers stored in the database into an M_H, as the console does.

    Prints the tally of every question (count and share per option, kept or dropped at the
    study's threshold), the edits of the kept answers and the changes against the base M_H and
    the current version. With --approve the M_H is stored as the next human-model version, its
    approver recorded as cli:USER.
    """
    import getpass

    from app.errors import AppError
    from app.services import human_models

    settings = load_settings()
    with database_session(settings) as session:
        try:
            proposal = human_models.propose(session, slug=slug)
            stored = None
            if approve:
                stored = human_models.approve_proposal(session, slug=slug, reviewed_sha256=None, approver=None,
                                                       approver_name=f"cli:{getpass.getuser()}")
        except AppError as error:
            fail(error.message)
    if json_output:
        print_json({
            "slug": slug, "study_version": proposal.study_version, "threshold": proposal.threshold,
            "answers_counted": proposal.answers_counted, "participants_counted": proposal.participants_counted,
            "participants_excluded": proposal.participants_excluded, "kept": list(proposal.kept),
            "dropped": list(proposal.dropped), "winners": proposal.winners,
            "tallies": {q.id: {o.value: o.count for o in q.options} for q in proposal.questions},
            "edits": list(proposal.edits), "sha256": proposal.sha256,
            "diff_base": proposal.diff_base.as_json(),
            "current_version": proposal.current_version,
            "diff_current": proposal.diff_current.as_json() if proposal.diff_current else None,
            "approved_version": stored.number if stored else None,
        })
        return
    typer.echo(f"{slug}: {proposal.answers_counted} answers from {proposal.participants_counted} participants "
               f"(study version {proposal.study_version}, threshold {proposal.threshold:g})")
    for q in proposal.questions:
        cells = ", ".join(f"{o.value} {o.count} ({o.share:.0%})" for o in q.options)
        verdict = f"kept: {q.winner}" if q.kept else ("dropped" if q.total else "no answers")
        typer.echo(f"  {q.id:<4} {cells:<44} {verdict}")
    typer.echo(f"kept {', '.join(proposal.kept) or 'none'}; dropped {', '.join(proposal.dropped) or 'none'}")
    for line in proposal.diff_base.summary_lines():
        typer.echo(f"  {line}")
    if proposal.current_version is not None:
        same = proposal.diff_current is not None and proposal.diff_current.identical
        typer.echo(f"against human-model version {proposal.current_version}: "
                   f"{'identical' if same else 'changed'}")
    if diff:
        typer.echo(proposal.diff_base.unified, nl=False)
    if stored is not None:
        typer.echo(f"approved as human-model version {stored.number} (sha256 {stored.sha256[:12]}...)")
    elif not approve:
        typer.echo("not stored: run again with --approve to make it the next human-model version")


def _print_table(slug: str, path: Path, threshold: float, kept: tuple[str, ...], base: bool,
                 rows: list[ProblemCheck], plans: int) -> None:
    if base:
        model = "human.pddl as shipped"
    else:
        model = (f"human.pddl + answers to {', '.join(kept) or 'no question'} "
                 f"(reference tally, threshold {threshold:g})")
    typer.echo(f"study {slug} ({path}): M_H = {model}; {plans} shipped plan(s) valid in M_R")
    header = ("problem", "split", "robot", "human", "expected", "optimal expected", "explicable", "plans")
    table = [header] + [(
        r.problem, r.split, _cell(r.robot_cost), _cell(r.human_cost),
        f"{r.expected_plans}{'' if r.expected_complete else '+'}",
        {True: "yes", False: "no", None: "?"}[r.optimal_is_expected] if r.status == "solved" else r.status,
        _cell(r.explicable_cost), str(r.plans_checked),
    ) for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    for row in table:
        cells = [row[0].ljust(widths[0]), row[1].ljust(widths[1])]
        cells += [c.rjust(w) if i != 5 else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths)) if i >= 2]
        typer.echo("  ".join(cells).rstrip())
    tests = [r for r in rows if r.split == "test" and r.status == "solved"]
    if tests:
        dearer = sum(1 for r in tests if r.explicable_cost is not None and r.robot_cost is not None
                     and r.explicable_cost > r.robot_cost)
        unexpected = sum(1 for r in tests if r.optimal_is_expected is False)
        typer.echo(f"test problems: optimal robot plan not expected on {unexpected} of {len(tests)}; "
                   f"explicable plan dearer on {dearer}, as cheap on {len(tests) - dearer}")


def _cell(value: int | None) -> str:
    return "-" if value is None else str(value)
