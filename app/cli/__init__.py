"""The `explicable` command line.

Each topic registers its commands on `cli` from its own module; importing this package stays
cheap (no web framework) so that planning commands start fast.
"""

from __future__ import annotations

import typer

cli = typer.Typer(
    name="explicable",
    help="Explicable planning: validate, plan, measure plan distances, learn, search, run studies.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def main() -> None:
    """Console-script entry point."""
    cli()


# Command modules register themselves on import (one line each).
from app.cli import study as _study  # noqa: E402,F401
from app.cli import distance as _distance  # noqa: E402,F401
from app.cli import serve as _serve  # noqa: E402,F401
from app.cli import planning as _planning  # noqa: E402,F401
from app.cli import search as _search  # noqa: E402,F401
from app.cli import learning as _learning  # noqa: E402,F401
