"""`explicable distance`: the three plan distances of a robot plan against the expected plans.

The robot plan runs in M_R, every expected plan (all cost-optimal loopless plans of M_H, up to
`--limit`) in M_H; the output is the feature vector against the distance-minimizing expected plan
(READING.md). Planner modules are imported inside the command so that `explicable --help` stays
cheap.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from app.cli import cli
from app.cli.errors import EXIT_NEGATIVE, EXIT_TIMEOUT, fail, print_json, reports_planner_errors, warn
from app.cli.options import JsonOption


@cli.command("distance")
@reports_planner_errors
def distance_command(
    robot: Annotated[Path, typer.Option("--robot", help="The robot's domain M_R (PDDL).")],
    human: Annotated[Path, typer.Option("--human", help="The human's model M_H (PDDL).")],
    problem: Annotated[Path, typer.Option("--problem", help="The problem (PDDL), shared by both.")],
    plan: Annotated[Path, typer.Option("--plan", help="The robot plan (IPC format), valid in M_R.")],
    mapping: Annotated[Path | None, typer.Option(
        "--mapping", help="TOML [actions] table, human_schema = \"robot_schema\" (or a list).")] = None,
    limit: Annotated[int, typer.Option("--limit", min=1, help="At most this many expected plans.")] = 1000,
    links: Annotated[str, typer.Option(
        "--links", help="Causal links: 'nguyen' (default, READING.md) or 'adjacent' (the paper's "
                        "literal adjacent-steps variant).")] = "nguyen",
    time_limit: Annotated[float | None, typer.Option(
        "--time-limit", min=0.0, help="Seconds allowed for enumerating E(P_H).")] = None,
    json_output: JsonOption = False,
) -> None:
    """Print dA, dC, dS, the composite and the distance-minimizing expected plan."""
    from planner.distances import LinkMode, best_expected, trace
    from planner.errors import PlanFormatError
    from planner.grounding import ground_pair
    from planner.mapping import resolve_mapping
    from planner.pddl import load_domain, load_problem
    from planner.plans import read_plan
    from planner.search import all_optimal_plans

    try:
        mode = LinkMode(links)
    except ValueError:
        fail(f"--links: expected 'nguyen' or 'adjacent', got '{links}'")
    robot_domain = load_domain(robot)
    human_domain = load_domain(human)
    task_problem = load_problem(problem, robot_domain)
    action_mapping, unused = resolve_mapping(mapping, robot_domain, human_domain)
    for name in unused:
        warn(f"{mapping}: entry '{name}' does not apply: the human model has no action '{name}'")
    steps = read_plan(plan)
    robot_task, human_task = ground_pair(robot_domain, human_domain, task_problem)

    mask = robot_task.fluent_mask | human_task.fluent_mask
    robot_run = trace(robot_task, steps, action_mapping.canonical_robot, fluent_mask=mask, links=mode,
                      source=str(plan))
    if not robot_run.goal_reached:
        raise PlanFormatError(f"the plan does not reach the goal of '{task_problem.name}' in "
                              f"'{robot_domain.name}'", str(plan))
    expected = all_optimal_plans(human_task, limit=limit, time_limit=time_limit)
    if not expected.plans:
        if expected.status == "timeout":
            fail(f"{human}: out of time enumerating the expected plans of M_H", EXIT_TIMEOUT)
        fail(f"{human}: M_H has no plan for '{task_problem.name}': no expected plan to compare with",
             EXIT_NEGATIVE)
    result = best_expected(robot_run, human_task, expected.plans, action_mapping, mask, links=mode)
    d = result.distances
    out: dict[str, Any] = {
        "action": d.action,
        "causal_link": d.causal_link,
        "state_sequence": d.state_sequence,
        "composite": d.composite,
        "expected_plan": list(result.expected_plan),
        "expected_plans": result.expected_count,
        "expected_complete": expected.complete,
        "expected_index": result.expected_index,
        "expected_cost": expected.cost,
        "robot_cost": robot_run.cost,
        "links": mode.value,
    }
    if json_output:
        print_json(out)
        return
    typer.echo(f"dA {d.action:.6f}\ndC {d.causal_link:.6f}\ndS {d.state_sequence:.6f}")
    typer.echo(f"composite {d.composite:.6f}")
    cut = "" if expected.complete else f", the set cut at --limit {limit} or by time"
    typer.echo(f"distance-minimizing expected plan: #{result.expected_index + 1} of "
               f"{result.expected_count} in E(P_H) (cost {expected.cost}{cut})")
    for step in result.expected_plan:
        typer.echo(f"  ({step})")
