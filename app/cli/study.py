"""`explicable study ...`: commands on study packages (folders under studies/).

The sub-typer `study_app` is shared: `study check` lives here, the web side attaches
`study import` to the same group. Planner modules are imported inside the commands so that
`explicable --help` stays cheap.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from app.cli import cli
from app.cli.errors import EXIT_NEGATIVE, EXIT_OK, EXIT_TIMEOUT, planner_errors, print_json

if TYPE_CHECKING:
    from planner.study_check import ProblemCheck

study_app = typer.Typer(
    name="study",
    help="Check and import study packages (robot model, human model, questionnaire, problems).",
    no_args_is_help=True,
)
cli.add_typer(study_app, name="study")


@study_app.command("check")
def check(
    study: Annotated[Path, typer.Argument(help="The study folder, e.g. studies/car.")],
    json: Annotated[bool, typer.Option("--json", help="Print a JSON list, one object per problem.")] = False,
    base_human: Annotated[bool, typer.Option(
        "--base-human", help="Plan with human.pddl as shipped, ignoring the questionnaire's reference tally.")] = False,
    limit: Annotated[int, typer.Option(help="Cap on the expected plans enumerated per problem.", min=1)] = 1000,
    time_limit: Annotated[float, typer.Option(help="Seconds allowed for each search.", min=0.0)] = 60.0,
) -> None:
    """Load a study, validate every shipped plan, and compare optimal and expected plans per problem.

    The human model is human.pddl plus the edits of the answers that the questionnaire's
    reference tally keeps at the study's threshold (the paper's Table 1 for the car study).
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
    if json:
        print_json([row.as_json() for row in rows])
    else:
        _print_table(loaded.slug, study, loaded.threshold, kept, base_human or not loaded.reference_tally, rows,
                     len(loaded.plans))
    statuses = {row.status for row in rows}
    raise typer.Exit(EXIT_TIMEOUT if "timeout" in statuses else EXIT_NEGATIVE if "unsolvable" in statuses
                     else EXIT_OK)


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
