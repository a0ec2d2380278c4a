"""`explicable db upgrade|current`: create and upgrade the platform's database schema.

Alembic and SQLAlchemy are imported inside the commands, so that planning commands never pay
for them.
"""

from __future__ import annotations

from typing import Annotated

import typer

from app.cli import cli
from app.cli.database import database_engine, database_error, load_settings, redact
from app.cli.errors import fail, print_json
from app.cli.options import JsonOption

db_app = typer.Typer(name="db", help="Create and upgrade the platform's database schema.", no_args_is_help=True)
cli.add_typer(db_app, name="db")


@db_app.command("upgrade")
def db_upgrade(
    revision: Annotated[str, typer.Option(help="Target revision.")] = "head",
    json_output: JsonOption = False,
) -> None:
    """Apply every migration up to REVISION (head by default) to DATABASE_URL's database."""
    from sqlalchemy.exc import SQLAlchemyError

    from app.migrate import upgrade

    settings = load_settings()
    try:
        status = upgrade(settings, revision)
    except SQLAlchemyError as error:
        fail(database_error(settings, error, hint=False))
    if json_output:
        print_json({"database": redact(settings.database_url), "revision": status.current, "head": status.head})
    else:
        typer.echo(f"database at revision {status.current} (head {status.head})")


@db_app.command("current")
def db_current(json_output: JsonOption = False) -> None:
    """Show the database's schema revision; exit 1 when it is behind the newest migration."""
    from app.migrate import migration_status

    with database_engine() as engine:
        status = migration_status(engine)
    if json_output:
        print_json({"revision": status.current, "head": status.head, "up_to_date": status.up_to_date})
    else:
        typer.echo(f"revision {status.current} (head {status.head})"
                   + ("" if status.up_to_date else ": run `explicable db upgrade`"))
    if not status.up_to_date:
        raise typer.Exit(1)
