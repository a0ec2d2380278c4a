"""`explicable serve`, `explicable db upgrade|current`, `explicable study import`.

The web stack (FastAPI, SQLAlchemy, Alembic) is imported inside the commands, so that planning
commands never pay for it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from app.cli import cli
from app.cli.errors import EXIT_BAD_INPUT, fail, one_line, print_json
from app.cli.study import study_app

if TYPE_CHECKING:
    from app.config import Settings

db_app = typer.Typer(name="db", help="Create and upgrade the platform's database schema.", no_args_is_help=True)
cli.add_typer(db_app, name="db")

JsonOption = Annotated[bool, typer.Option("--json", help="Print machine-readable JSON.")]


def _settings() -> Settings:
    from pydantic import ValidationError

    from app.config import Settings

    try:
        return Settings()
    except ValidationError as error:
        messages = "; ".join(str(e.get("msg", "")).removeprefix("Value error, ") for e in error.errors())
        fail(f"settings: {messages}")


def _redact(url: str) -> str:
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)


@db_app.command("upgrade")
def db_upgrade(
    revision: Annotated[str, typer.Option(help="Target revision.")] = "head",
    json_output: JsonOption = False,
) -> None:
    """Apply every migration up to REVISION (head by default) to DATABASE_URL's database."""
    from sqlalchemy.exc import SQLAlchemyError

    from app.migrate import upgrade

    settings = _settings()
    try:
        status = upgrade(settings, revision)
    except SQLAlchemyError as error:
        fail(f"{_redact(settings.database_url)}: {one_line(str(error.orig if hasattr(error, 'orig') else error))}")
    if json_output:
        print_json({"database": _redact(settings.database_url), "revision": status.current, "head": status.head})
    else:
        typer.echo(f"database at revision {status.current} (head {status.head})")


@db_app.command("current")
def db_current(json_output: JsonOption = False) -> None:
    """Show the database's schema revision; exit 1 when it is behind the newest migration."""
    from app.db import make_engine
    from app.migrate import migration_status

    settings = _settings()
    engine = make_engine(settings)
    try:
        status = migration_status(engine)
    finally:
        engine.dispose()
    if json_output:
        print_json({"revision": status.current, "head": status.head, "up_to_date": status.up_to_date})
    else:
        typer.echo(f"revision {status.current} (head {status.head})"
                   + ("" if status.up_to_date else ": run `explicable db upgrade`"))
    if not status.up_to_date:
        raise typer.Exit(1)


@cli.command("serve")
def serve(
    host: Annotated[str | None, typer.Option(help="Address to listen on (default HOST, 127.0.0.1).")] = None,
    port: Annotated[int | None, typer.Option(help="Port (default PORT, 8000).")] = None,
    json_output: JsonOption = False,
) -> None:
    """Serve the study platform (the database must be migrated: `explicable db upgrade`)."""
    import uvicorn

    from app.db import make_engine
    from app.main import create_app
    from app.migrate import migration_status

    settings = _settings()
    engine = make_engine(settings)
    try:
        status = migration_status(engine)
    finally:
        engine.dispose()
    if not status.up_to_date:
        fail(f"{_redact(settings.database_url)}: schema at revision {status.current}, expected "
             f"{status.head}; run `explicable db upgrade` first")
    host = host or settings.host
    port = port or settings.port
    if json_output:
        print_json({"url": f"http://{host}:{port}/", "database": _redact(settings.database_url)})
    else:
        typer.echo(f"Explicable on http://{host}:{port}/ (database {_redact(settings.database_url)})")
    uvicorn.run(create_app(settings), host=host, port=port, log_level="info", proxy_headers=True)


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
    from sqlalchemy.exc import SQLAlchemyError

    from app.db import make_engine, make_session_factory, run_write
    from app.services.importer import ImportResult, database_has_studies, import_package, load_package
    from planner.errors import PlannerError

    settings = _settings()
    packages = []
    for path in paths:
        if not path.is_dir():
            fail(f"{path}: not a study folder")
        try:
            packages.append(load_package(path))
        except PlannerError as error:
            fail(error)
    engine = make_engine(settings)
    try:
        with make_session_factory(engine)() as session:
            if if_empty and database_has_studies(session):
                results = [ImportResult(p.slug, "skipped", None, len(p.problems), len(p.plans), str(p.root))
                           for p in packages]
            else:
                try:
                    results = run_write(session, lambda s: [import_package(s, p) for p in packages])
                except PlannerError as error:
                    fail(error)
    except SQLAlchemyError as error:  # e.g. not migrated: one line, never a traceback
        fail(f"{_redact(settings.database_url)}: {one_line(str(getattr(error, 'orig', None) or error))}"
             " (did you run `explicable db upgrade`?)", EXIT_BAD_INPUT)
    finally:
        engine.dispose()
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
    from sqlalchemy import select

    from app.db import make_engine, make_session_factory, run_write
    from app.models import Study

    if phase not in ("train", "test"):
        fail(f"{slug}: phase must be train or test, not {phase!r}")
    settings = _settings()
    engine = make_engine(settings)

    def work(session):  # type: ignore[no-untyped-def]
        study = session.scalar(select(Study).where(Study.slug == slug))
        if study is None:
            return None
        study.current_phase = phase
        return study.slug

    try:
        with make_session_factory(engine)() as session:
            found = run_write(session, work)
    finally:
        engine.dispose()
    if found is None:
        fail(f"{slug}: no such study in {_redact(settings.database_url)}")
    if json_output:
        print_json({"slug": slug, "phase": phase})
    else:
        typer.echo(f"{slug}: new participants now label the {phase} plans")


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
    from sqlalchemy import select

    from app.db import make_engine, make_session_factory
    from app.models import Study
    from app.services.export import export_study

    settings = _settings()
    engine = make_engine(settings)
    try:
        with make_session_factory(engine)() as session:
            study = session.scalar(select(Study).where(Study.slug == slug))
            if study is None:
                fail(f"{slug}: no such study in {_redact(settings.database_url)}")
            result = export_study(session, study, include_unsubmitted=include_unsubmitted)
    finally:
        engine.dispose()
    output.write_text(result.labels_csv, encoding="utf-8")
    if answers is not None:
        answers.write_text(result.answers_csv, encoding="utf-8")
    summary = {"slug": slug, "labels": str(output), "label_rows": result.label_rows,
               "answers": str(answers) if answers else None, "answer_rows": result.answer_rows,
               "participants": result.participants}
    if json_output:
        print_json(summary)
    else:
        typer.echo(f"{slug}: {result.label_rows} labels from {result.participants} participants -> {output}"
                   + (f"; {result.answer_rows} answers -> {answers}" if answers else ""))
