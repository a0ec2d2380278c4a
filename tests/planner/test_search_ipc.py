"""The must-show of issue 2 on every pair under ../shared/ipc: the built-in optimal cost equals
Fast Downward's and fd_costs.tsv, and every plan either planner returns validates with our
validator and with VAL."""

from __future__ import annotations

import pytest
from ipc_benchmarks import ipc_params
from planning_oracles import val_validate

from planner.fast_downward import solve
from planner.grounding import ground
from planner.pddl import load_domain, load_problem
from planner.search import optimal_plan
from planner.validate import validate


@pytest.mark.slow
@pytest.mark.parametrize("instance", ipc_params())
def test_builtin_and_fast_downward_agree_on_the_optimal_cost_and_their_plans_validate(instance) -> None:
    d = load_domain(instance.domain)
    task = ground(d, load_problem(instance.problem, d))
    ours = optimal_plan(task, time_limit=120)
    fd = solve(instance.domain, instance.problem, time_limit=120)
    assert ours.status == fd.status == "solved"
    assert ours.cost == fd.cost == instance.cost
    for who, plan in (("built-in", ours.plan), ("Fast Downward", fd.plan)):
        assert plan is not None
        v = validate(task, plan)
        assert v.valid and v.cost == instance.cost, f"{who}: {v.message}"
        val = val_validate(instance.domain, instance.problem, plan)
        assert val.valid, f"VAL rejects the {who} plan:\n{val.output}"
        assert val.value == instance.cost
    assert len(fd.plan) == instance.length
