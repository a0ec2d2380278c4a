"""`explicable worker` and the loop's study commands: `study retrain|generate|publish|results`.

The study commands run the same job code the dashboard's jobs run, in the foreground: the job
is recorded in the database (it shows on the dashboard like any other), its tasks run in this
process with a terminal progress bar, and Ctrl-C cancels it, keeping what was found so far.
`explicable worker` serves the PostgreSQL queue (procrastinate); on SQLite `explicable serve`
starts its own worker process. Web and planner modules are imported inside the commands.
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Annotated

import typer

from app.cli import cli
from app.cli.errors import fail, one_line, print_json

if TYPE_CHECKING:
    from app.config import Settings

JsonOption = Annotated[bool, typer.Option("--json", help="Machine-readable JSON on stdout.")]


def _settings() -> Settings:
    from app.cli.serve import _settings as settings

    return settings()


@cli.command("worker")
def worker_command(
    concurrency: Annotated[int, typer.Option(min=1, help="Tasks run at once by this process.")] = 1,
    json_output: JsonOption = False,
) -> None:
    """Run a job worker on DATABASE_URL's PostgreSQL queue until Ctrl-C or SIGTERM.

    Start one per core on as many machines as the lab has; each takes one task at a time (one
    test problem of a generation job, one retraining). Tasks a dead worker left running are
    marked failed when a worker starts.
    """
    from app.jobs.queue import run_worker
    from app.jobs.runner import worker_name

    settings = _settings()
    if settings.is_sqlite:
        fail("explicable worker serves the PostgreSQL queue; on SQLite `explicable serve` runs its own "
             "worker process (set DATABASE_URL to a postgresql+psycopg:// URL)")

    def ready() -> None:
        if json_output:
            print_json({"worker": worker_name(), "queue": "explicable", "concurrency": concurrency})
        else:
            typer.echo(f"worker {worker_name()} waiting for jobs (concurrency {concurrency})")
        sys.stdout.flush()

    try:
        run_worker(settings.database_url, concurrency=concurrency, on_ready=ready)
    except Exception as exc:  # an unreachable database: one line, never a traceback
        fail(f"worker: {one_line(str(exc))}")
