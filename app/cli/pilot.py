"""`explicable pilot`: the whole study with simulated participants, before recruiting anyone.

The pilot and its participants live in `app.pilot`; this module reads the options, shows a
progress bar per stage (the crowds by participants done, the loop's jobs by their own progress) and turns the pilot's failures into one-line errors.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any

import typer

from app.cli import cli
from app.cli.errors import fail, one_line, print_json
from app.cli.options import JsonOption


def _mix(values: list[str]) -> tuple[tuple[Path, float], ...]:
    out = []
    for value in values:
        path, _, share = value.rpartition(":")
        try:
            fraction = float(share)
        except ValueError:
            fail(f"--mix {value}: expected FILE:SHARE, e.g. other.pddl:0.2")
        if not path or not Path(path).is_file():
            fail(f"--mix {value}: no such file {path!r}")
        out.append((Path(path), fraction))
    return tuple(out)


def _counts(text: str) -> list[int]:
    try:
        counts = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        fail(f"--sweep {text}: expected participant counts separated by commas, e.g. 5,10,20")
    if not counts or min(counts) < 1:
        fail(f"--sweep {text}: every count must be a positive whole number")
    return counts


@cli.command("pilot")
def pilot(
    study: Annotated[Path, typer.Argument(help="The study package folder.", exists=True, file_okay=False)],
    participants: Annotated[int, typer.Option(min=1, help="Training-phase participants.")] = 20,
    test_participants: Annotated[int, typer.Option(min=1, help="Test-phase participants.")] = 10,
    noise: Annotated[float, typer.Option(min=0.0, max=1.0, help="Chance each judgement and answer flips.")] = 0.1,
    seed: Annotated[int, typer.Option(help="Seed of the simulated participants.")] = 0,
    out: Annotated[Path, typer.Option(help="Folder for report.html, report.json and the server's files.")] = Path("pilot"),
    true_human: Annotated[Path | None, typer.Option(
        exists=True, dir_okay=False, help="M_H* (PDDL domain); default: the base M_H with the reference answers.")] = None,
    mix: Annotated[list[str] | None, typer.Option(help="FILE:SHARE: a share of participants holds another M_H*.")] = None,
    url: Annotated[str | None, typer.Option(help="Pilot on this server instead of a fresh local one.")] = None,
    admin: Annotated[str | None, typer.Option(help="Admin account on --url (password in EXPLICABLE_ADMIN_PASSWORD).")] = None,
    sweep: Annotated[str | None, typer.Option(help="Participant counts, e.g. 5,10,20,40: the power curve.")] = None,
    seeds: Annotated[int, typer.Option(min=1, help="Repetitions per count in a sweep.")] = 1,
    parallel: Annotated[int, typer.Option(min=1, help="Sweep runs at once.")] = 1,
    search_seconds: Annotated[float, typer.Option(min=0.1, help="Search time per test problem.")] = 60.0,
    algorithm: Annotated[str | None, typer.Option(
        help="Retrain with this algorithm (ridge, adaboost, decision_tree, random_forest); default: the best "
             "held-out R^2 of all four.")] = None,
    json_output: JsonOption = False,
) -> None:
    """Run the study's whole loop with simulated participants through a real server, and report
    whether it recovers M_H* and produces plans people prefer."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from app.pilot.browser import PilotHTTPError
    from app.pilot.run import PilotConfig, run_pilot
    from app.pilot.sweep import run_sweep
    from planner.errors import PlannerError

    config = PilotConfig(study=study, participants=participants, test_participants=test_participants, noise=noise,
                         seed=seed, out=out, true_human=true_human, mix=_mix(mix or []), url=url, admin=admin,
                         algorithm=algorithm)
    started = time.perf_counter()
    bars = Progress(TextColumn("{task.description:<12}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                    TimeElapsedColumn(), console=Console(stderr=True), disable=json_output or sweep is not None)
    current: list[Any] = []

    def stage(name: str) -> None:
        """A new stage: the previous one's bar is full, a new bar starts."""
        if current:
            bars.update(current[-1], completed=1.0)
        current.append(bars.add_task(name.replace("_", " "), total=1.0))

    def progress(_stage: str, fraction: float) -> None:
        if current:
            bars.update(current[-1], completed=fraction)

    def sweep_run(n: int, seed: int) -> None:
        if not json_output:
            typer.echo(f"[{time.perf_counter() - started:7.1f} s] sweep run N={n} seed={seed} done", err=True)

    if sweep is not None and url is not None:
        fail("--sweep runs independent pilots, each on a fresh local server of its own; leave out --url")
    try:
        if sweep is not None:
            data = run_sweep(config, _counts(sweep), seeds=seeds, parallel=parallel, search_seconds=search_seconds,
                             on_run=lambda n, s, r: sweep_run(n, s))
            if json_output:
                print_json(data)
            else:
                typer.echo(f"power curve of {len(data['runs'])} pilots: {out / 'sweep.svg'} ({out / 'sweep.json'})")
            return
        with bars:
            report = run_pilot(config, on_stage=stage, on_progress=progress, search_seconds=search_seconds)
            if current:
                bars.update(current[-1], completed=1.0)
    except (PilotHTTPError, PlannerError, RuntimeError, ValueError, OSError) as exc:
        fail(one_line(str(exc)))
    if json_output:
        print_json(report)
        return
    typer.echo(f"questions recovered: {report['questions_recovered']} of {report['questions_decided']} decided by M_H*")
    typer.echo(f"changes missed: {len(report['edits']['missed'])} "
               f"({len(report['edits']['not_expressible'])} no answer can express), "
               f"wrongly added: {len(report['edits']['wrongly_added'])}")
    typer.echo(f"held-out R^2: {report['heldout_r2']}")
    w = report["wilcoxon"]
    typer.echo(f"Wilcoxon: statistic {w.get('statistic')}, p = {w.get('p_value')}")
    typer.echo(f"report: {out / 'report.html'} ({report['seconds']['total']:.0f} s)")
