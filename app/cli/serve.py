"""`explicable serve`: the study platform over HTTP.

The web stack (FastAPI, uvicorn, SQLAlchemy) is imported inside the command, so that planning
commands never pay for it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated

import typer

from app.cli import cli
from app.cli.database import database_engine, load_settings, redact
from app.cli.errors import fail, print_json
from app.cli.options import JsonOption

if TYPE_CHECKING:
    from app.config import Settings


@cli.command("serve")
def serve(
    host: Annotated[str | None, typer.Option(help="Address to listen on (default HOST, 127.0.0.1).")] = None,
    port: Annotated[int | None, typer.Option(help="Port (default PORT, 8000).")] = None,
    workers: Annotated[int, typer.Option(min=1, max=64, help="Server processes (see the README's load figures).")] = 1,
    access_log: Annotated[bool, typer.Option(help="Log every request (off under heavy load saves CPU).")] = True,
    worker: Annotated[bool, typer.Option(
        "--worker/--no-worker", help="On SQLite, run jobs in a worker process beside the server.")] = True,
    json_output: JsonOption = False,
) -> None:
    """Serve the study platform (the database must be migrated: `explicable db upgrade`).

    On SQLite a job worker process runs beside the server (retraining and generation never run
    in the web process); on PostgreSQL jobs go to `explicable worker` processes."""
    import uvicorn

    from app.migrate import migration_status

    settings = load_settings()
    with database_engine(settings) as engine:
        status = migration_status(engine)
    if not status.up_to_date:
        fail(f"{redact(settings.database_url)}: schema at revision {status.current}, expected "
             f"{status.head}; run `explicable db upgrade` first")
    host = host or settings.host
    port = port or settings.port
    _hint_first_admin(settings, f"http://{host}:{port}/admin")
    if json_output:
        print_json({"url": f"http://{host}:{port}/", "database": redact(settings.database_url), "workers": workers})
    else:
        typer.echo(f"Explicable on http://{host}:{port}/ (database {redact(settings.database_url)}, "
                   f"{workers} server process{'es' if workers > 1 else ''})")
    from app.jobs.embedded import embedded_worker

    with embedded_worker(settings, enabled=worker):
        # Each server process builds the app from the same environment (app.main:factory).
        uvicorn.run("app.main:factory", factory=True, host=host, port=port, workers=workers, log_level="info",
                    access_log=access_log, proxy_headers=True,
                    # Longer than uvicorn's 5 s: a participant's next form comes within seconds, and a
                    # connection closed just as it is reused fails that request in the browser.
                    timeout_keep_alive=30)


def _hint_first_admin(settings: Settings, console_url: str) -> None:
    """Say how to make the first console account when no admin can log in yet (`make run`)."""
    from app.cli.database import database_session
    from app.services.accounts import has_active_admin

    with database_session(settings) as session:
        if has_active_admin(session):
            return
    typer.echo(f"No admin account yet: create the first with `explicable user create EMAIL --role admin` "
               f"(it asks for a password), then log in at {console_url}", err=True)
