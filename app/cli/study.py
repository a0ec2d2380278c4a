"""`explicable study ...`: commands on study packages (folders under studies/).

The sub-typer `study_app` is shared: `study check` lives here, the web side attaches
`study import` to the same group. Planner modules are imported inside the commands so that
`explicable --help` stays cheap.
"""

from __future__ import annotations

import typer

from app.cli import cli

study_app = typer.Typer(
    name="study",
    help="Check and import study packages (robot model, human model, questionnaire, problems).",
    no_args_is_help=True,
)
cli.add_typer(study_app, name="study")
