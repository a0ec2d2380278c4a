"""The grounded task: atoms and actions as integers, states as Python-int bitsets.

Bit i of a state is set iff atom i holds. Applying an action and testing applicability are a few
integer operations, and states hash and compare as ints, which is what the searches need.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

from planner.pddl.model import Domain, Problem


@dataclass(frozen=True, slots=True)
class GroundAction:
    """One instantiated action schema. `name` is the canonical "schema arg1 arg2" form."""

    name: str
    schema: str
    args: tuple[str, ...]
    pre_pos: int
    pre_neg: int
    add: int
    delete: int
    cost: int

    def applicable(self, state: int) -> bool:
        return (state & self.pre_pos) == self.pre_pos and not (state & self.pre_neg)

    def apply(self, state: int) -> int:
        """PDDL semantics: deletes first, then adds (an atom both added and deleted holds)."""
        return (state & ~self.delete) | self.add


@dataclass(frozen=True, slots=True)
class Task:
    """A grounded planning task. `atoms[i]` is "(pred a b)"; see the module docstring."""

    atoms: tuple[str, ...]
    init: int
    goal_pos: int
    goal_neg: int
    actions: tuple[GroundAction, ...]
    fluent_mask: int
    domain: Domain = field(compare=False, repr=False)
    problem: Problem = field(compare=False, repr=False)
    action_index: dict[str, int] = field(default_factory=dict, compare=False, repr=False)
    atom_index: dict[str, int] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        self.action_index.update({a.name: i for i, a in enumerate(self.actions)})
        self.atom_index.update({a: i for i, a in enumerate(self.atoms)})

    def is_goal(self, state: int) -> bool:
        return (state & self.goal_pos) == self.goal_pos and not (state & self.goal_neg)

    def applicable(self, state: int) -> Iterator[GroundAction]:
        """Every action applicable in `state`, in the task's (sorted, deterministic) order."""
        for a in self.actions:
            if (state & a.pre_pos) == a.pre_pos and not (state & a.pre_neg):
                yield a

    def atom_names(self, state: int) -> list[str]:
        """The atoms true in `state`, in atom order."""
        return [self.atoms[i] for i in iter_bits(state)]

    def action(self, name: str) -> GroundAction | None:
        i = self.action_index.get(name)
        return None if i is None else self.actions[i]


def iter_bits(x: int) -> Iterator[int]:
    """Indices of the set bits of `x`, lowest first."""
    while x:
        low = x & -x
        yield low.bit_length() - 1
        x ^= low


def popcount(x: int) -> int:
    return x.bit_count()
