"""What the plan page animates, computed once at import with the planner's own validator.

The browser never simulates PDDL: it gets the initial atoms, the goal, and for every step the
atoms the action added and deleted, exactly as `planner.validate` computed them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.pddl.model import Domain, Problem


def plan_animation(domain: Domain, problem: Problem, steps: Sequence[str], *,
                   source: str) -> tuple[dict[str, Any], int]:
    """The animation data and cost of `steps` in `problem`; `StudyError` if the plan is invalid."""
    from planner.errors import StudyError
    from planner.grounding import ground
    from planner.validate import validate

    task = ground(domain, problem)
    result = validate(task, steps)
    if not result.valid:
        raise StudyError(f"{source}: {result.message}")
    frames = []
    for k, action in enumerate(result.steps, start=1):
        before, after = result.states[k - 1], result.states[k]
        frames.append({
            "action": action,
            "added": task.atom_names(after & ~before),
            "deleted": task.atom_names(before & ~after),
        })
    objects = {p.name: p.type for p in (*domain.constants, *problem.objects)}
    changing = sorted({atom.predicate for a in domain.actions for atom in (*a.add_effects, *a.del_effects)})
    animation = {
        "initial": task.atom_names(task.init),
        "fluents": changing,
        "goal": [str(literal) for literal in problem.goal],
        "objects": objects,
        "steps": frames,
    }
    return animation, result.cost
