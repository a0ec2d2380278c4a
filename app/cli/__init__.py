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
    """Console-script entry point.

    Usage mistakes (a missing argument, a value out of range) get one line on stderr and exit
    status 2, like every other bad input, instead of click's framed usage box.
    """
    import sys

    try:
        code = cli(standalone_mode=False)
    except typer.Abort:
        typer.echo("aborted", err=True)
        sys.exit(130)
    except Exception as exc:
        # Click's usage errors (vendored inside typer, so matched by shape, not by class).
        message = getattr(exc, "format_message", None)
        if message is None or not isinstance(getattr(exc, "exit_code", None), int):
            raise
        ctx = getattr(exc, "ctx", None)
        command = ctx.command_path if ctx is not None else "explicable"
        typer.echo(f"{command}: {' '.join(message().split())} (see '{command} --help')", err=True)
        sys.exit(exc.exit_code)  # type: ignore[attr-defined]
    sys.exit(code if isinstance(code, int) else 0)


# One module per noun (or verb of the planning core); each registers its commands on import.
# The order here is the order of `explicable --help`.
from app.cli import study as _study  # noqa: E402,F401
from app.cli import distance as _distance  # noqa: E402,F401
from app.cli import db as _db  # noqa: E402,F401
from app.cli import user as _user  # noqa: E402,F401
from app.cli import serve as _serve  # noqa: E402,F401
from app.cli import planning as _planning  # noqa: E402,F401
from app.cli import search as _search  # noqa: E402,F401
from app.cli import learning as _learning  # noqa: E402,F401
