"""`explicable study check|import|phase|export`: study packages (folders under studies/) and the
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
    from planner.study_check import check_study

    with planner_errors():
        loaded = load_study(study)
        if base_human:
            human, kept = loaded.human, ()
        else:
            human, kept = reference_human(loaded)
        rows = check_study(loaded, human, plan_limit=limit, time_limit=time_limit)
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
    paths: Annotated[list[Path], typer.Argument(help="Study package folders, e.g. studies/car.")],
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
        if not path.is_dir():
            fail(f"{path}: not a study folder")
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
    output: Annotated[Path, typer.Option("-o", "--output", help="LABELS.csv to write.")],
    answers: Annotated[Path | None, typer.Option("--answers", help="Also write questionnaire answers here.")] = None,
    include_unsubmitted: Annotated[bool, typer.Option(
        "--include-unsubmitted", help="Also export labels of plans not submitted (abandoned, lapsed).")] = False,
    json_output: JsonOption = False,
) -> None:
    """Write participants' labels as LABELS.csv (the input of `explicable features`)."""
    from app.services.export import export_study
    from app.services.studies import find_study

    settings = load_settings()
    with database_session(settings) as session:
        study = find_study(session, slug=slug)
        if study is None:
            fail(f"{slug}: no such study in {redact(settings.database_url)}")
        result = export_study(session, study, include_unsubmitted=include_unsubmitted)
    try:
        output.write_text(result.labels_csv, encoding="utf-8")
        if answers is not None:
            answers.write_text(result.answers_csv, encoding="utf-8")
    except OSError as exc:
        fail(f"{exc.filename}: cannot write ({exc.strerror})")
    summary = {"slug": slug, "labels": str(output), "label_rows": result.label_rows,
               "answers": str(answers) if answers else None, "answer_rows": result.answer_rows,
               "participants": result.participants}
    if json_output:
        print_json(summary)
    else:
        typer.echo(f"{slug}: {result.label_rows} labels from {result.participants} participants -> {output}"
                   + (f"; {result.answer_rows} answers -> {answers}" if answers else ""))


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
