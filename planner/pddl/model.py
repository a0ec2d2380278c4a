"""Immutable PDDL values: what a parsed domain or problem *is*, independent of any text.

Names are lower-case (PDDL is case-insensitive). Source positions are kept for error messages but
excluded from equality, so that parse -> print -> parse yields an equal model.
"""

from __future__ import annotations

from dataclasses import dataclass, field

OBJECT = "object"
EQUALITY = "="
TOTAL_COST = "total-cost"


@dataclass(frozen=True, slots=True)
class Pos:
    """Where an item was written: 1-based line and column in `file`."""

    file: str = "<string>"
    line: int = 0
    column: int = 0


NOWHERE = Pos()


@dataclass(frozen=True, slots=True)
class Parameter:
    """A typed name: an action parameter (`?x`), a constant or an object."""

    name: str
    type: str = OBJECT
    pos: Pos = field(default=NOWHERE, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class TypeDef:
    """One declaration `name - parent` of the `:types` section (`object` at the root).

    A type declared under two parents (`area - object` and `area crate - surface`, as in the IPC
    storage domain) has one `TypeDef` per parent and is a subtype of each, as Fast Downward reads it.
    """

    name: str
    parent: str = OBJECT


def either_type(alternatives: tuple[str, ...]) -> str:
    """The type text of `(either a b)`; only predicate declarations use it (as Fast Downward allows)."""
    return "(either " + " ".join(alternatives) + ")"


def type_alternatives(type_name: str) -> tuple[str, ...]:
    """The types an argument type admits: `(either a b)` admits a and b, a type name itself.

    Type names cannot contain parentheses, so the `(either ...)` text cannot be mistaken for one;
    keeping it as text lets the printer write it back unchanged.
    """
    if type_name.startswith("(either "):
        return tuple(type_name[len("(either "):-1].split())
    return (type_name,)


@dataclass(frozen=True, slots=True)
class PredicateDef:
    name: str
    parameters: tuple[Parameter, ...]


@dataclass(frozen=True, slots=True)
class FunctionDef:
    name: str
    parameters: tuple[Parameter, ...]


@dataclass(frozen=True, slots=True)
class Atom:
    """`(predicate arg ...)`; args are variables (`?x`) or object names. `=` is equality."""

    predicate: str
    args: tuple[str, ...] = ()
    pos: Pos = field(default=NOWHERE, compare=False, repr=False)

    def __str__(self) -> str:
        return "(" + " ".join((self.predicate, *self.args)) + ")"


@dataclass(frozen=True, slots=True)
class Literal:
    """An atom or its negation."""

    atom: Atom
    positive: bool = True

    def __str__(self) -> str:
        return str(self.atom) if self.positive else f"(not {self.atom})"


@dataclass(frozen=True, slots=True)
class FunctionTerm:
    """`(function arg ...)`, e.g. `(road-length ?from ?to)` as an action's cost."""

    name: str
    args: tuple[str, ...] = ()
    pos: Pos = field(default=NOWHERE, compare=False, repr=False)

    def __str__(self) -> str:
        return "(" + " ".join((self.name, *self.args)) + ")"


Cost = int | FunctionTerm


@dataclass(frozen=True, slots=True)
class Action:
    """A STRIPS action schema with negative preconditions, equality and an optional cost.

    `cost` is the amount of `(increase (total-cost) ...)`; None when the action has no cost effect
    (it then costs 0 under `:action-costs` and 1 otherwise; see `Domain.default_cost`).
    """

    name: str
    parameters: tuple[Parameter, ...] = ()
    precondition: tuple[Literal, ...] = ()
    add_effects: tuple[Atom, ...] = ()
    del_effects: tuple[Atom, ...] = ()
    cost: Cost | None = None
    pos: Pos = field(default=NOWHERE, compare=False, repr=False)


@dataclass(frozen=True, slots=True)
class Domain:
    name: str
    requirements: tuple[str, ...] = ()
    types: tuple[TypeDef, ...] = ()
    constants: tuple[Parameter, ...] = ()
    predicates: tuple[PredicateDef, ...] = ()
    functions: tuple[FunctionDef, ...] = ()
    actions: tuple[Action, ...] = ()
    source: str = field(default="<string>", compare=False, repr=False)

    @property
    def has_action_costs(self) -> bool:
        return ":action-costs" in self.requirements

    @property
    def default_cost(self) -> int:
        """Cost of an action without a cost effect: 0 under `:action-costs` (IPC), else 1."""
        return 0 if self.has_action_costs else 1

    def type_parents(self) -> dict[str, tuple[str, ...]]:
        """Each declared type's parents in declaration order (usually one); `object` has none."""
        parents: dict[str, tuple[str, ...]] = {}
        for t in self.types:
            parents[t.name] = (*parents.get(t.name, ()), t.parent)
        return parents

    def action(self, name: str) -> Action | None:
        for a in self.actions:
            if a.name == name:
                return a
        return None

    def predicate(self, name: str) -> PredicateDef | None:
        for p in self.predicates:
            if p.name == name:
                return p
        return None


@dataclass(frozen=True, slots=True)
class NumericFact:
    """`(= (function arg ...) value)` in a problem's initial state."""

    term: FunctionTerm
    value: int


@dataclass(frozen=True, slots=True)
class Problem:
    name: str
    domain_name: str
    objects: tuple[Parameter, ...] = ()
    init: tuple[Atom, ...] = ()
    numeric_init: tuple[NumericFact, ...] = ()
    goal: tuple[Literal, ...] = ()
    metric: str | None = None
    source: str = field(default="<string>", compare=False, repr=False)
