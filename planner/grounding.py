"""Ground a domain and problem into a `Task`, keeping only relaxed-reachable atoms and actions.

Reachability is the usual delete-relaxation fixpoint: an action is instantiated once all its
positive preconditions are reachable atoms, and its add effects become reachable. Bindings come
from joining the positive preconditions against the reached atoms (so schemas with many
parameters never enumerate the full cross product); parameters no positive precondition binds
range over the objects of their type. Negative preconditions on static atoms that hold initially,
and violated equalities, prune an instantiation. The fixpoint is computed as Fast Downward's
translator computes it, one reached fact at a time (see `_Grounder`); the result does not depend
on that order, since atoms and actions are sorted by name.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from itertools import repeat
from operator import itemgetter
from typing import Any

from planner.errors import PDDLValidationError
from planner.pddl.model import EQUALITY, Action, Atom, Domain, FunctionTerm, Literal, Parameter, Problem
from planner.pddl.parser import ancestors
from planner.task import GroundAction, Task

Fact = tuple[str, tuple[str, ...]]


def fact_name(fact: Fact) -> str:
    """The printed form of a ground atom: "(pred a b)"."""
    pred, args = fact
    return "(" + " ".join((pred, *args)) + ")"


@dataclass(frozen=True, slots=True)
class _Instance:
    """A ground action before atoms are numbered."""

    name: str
    schema: str
    args: tuple[str, ...]
    pre_pos: tuple[Fact, ...]
    pre_neg: tuple[Fact, ...]
    add: tuple[Fact, ...]
    delete: tuple[Fact, ...]
    cost: int


@dataclass(frozen=True, slots=True)
class _Explored:
    reached: frozenset[Fact]
    instances: tuple[_Instance, ...]
    init: frozenset[Fact]
    goal: tuple[Literal, ...]


def objects_by_type(domain: Domain, problem: Problem) -> dict[str, list[str]]:
    """For every type, the sorted objects (constants included) of that type or a subtype."""
    parents = domain.type_parents()
    everything = {c.name: c.type for c in domain.constants}
    everything.update({o.name: o.type for o in problem.objects})
    found: dict[str, list[str]] = {t: [] for t in ("object", *parents)}
    for o, ot in everything.items():
        for t in ancestors(ot, parents):
            found.setdefault(t, []).append(o)
    return {t: sorted(objs) for t, objs in found.items()}


def _substitute(args: tuple[str, ...], binding: dict[str, str]) -> tuple[str, ...]:
    return tuple(binding.get(a, a) for a in args)


def _getter(terms: tuple[str, ...], slot: dict[str, int]) -> Callable[[tuple[str, ...]], tuple[str, ...]]:
    """A function from an instantiation's values (parameters, then the schema's constants) to
    the ground arguments of `terms`; `itemgetter` keeps the work in C."""
    positions = [slot[t] for t in terms]
    if len(positions) > 1:
        return itemgetter(*positions)  # type: ignore[return-value]
    if positions:
        return itemgetter(slice(positions[0], positions[0] + 1))  # type: ignore[return-value]
    return lambda values: ()


class _Template:
    """One action schema compiled for instantiation: every atom of it as (predicate, getter)."""

    def __init__(self, schema: Action, grounder: _Grounder) -> None:
        self.schema = schema
        self.grounder = grounder
        terms = [t for lit in schema.precondition for t in lit.atom.args]
        terms += [t for a in (*schema.add_effects, *schema.del_effects) for t in a.args]
        if isinstance(schema.cost, FunctionTerm):
            terms += schema.cost.args
        self.constants = tuple(dict.fromkeys(t for t in terms if not t.startswith("?")))
        slot = {p.name: i for i, p in enumerate(schema.parameters)}
        slot.update({c: len(slot) + j for j, c in enumerate(self.constants)})
        self.equalities = [(slot[lit.atom.args[0]], slot[lit.atom.args[1]], lit.positive)
                           for lit in schema.precondition if lit.atom.predicate == EQUALITY]
        self.pre_pos = [(lit.atom.predicate, _getter(lit.atom.args, slot)) for lit in schema.precondition
                        if lit.positive and lit.atom.predicate != EQUALITY]
        negatives = [lit.atom for lit in schema.precondition if not lit.positive and lit.atom.predicate != EQUALITY]
        self.static_neg = [(a.predicate, _getter(a.args, slot)) for a in negatives if a.predicate in grounder.static]
        self.pre_neg = [(a.predicate, _getter(a.args, slot)) for a in negatives if a.predicate not in grounder.static]
        self.add = [(a.predicate, _getter(a.args, slot)) for a in schema.add_effects]
        self.delete = [(a.predicate, _getter(a.args, slot)) for a in schema.del_effects]
        self.cost_term = (schema.cost.name, _getter(schema.cost.args, slot)) if isinstance(
            schema.cost, FunctionTerm) else None

    def instantiate(self, args: tuple[str, ...]) -> _Instance | None:
        """The ground action for parameter values `args`; None when an equality or a static
        negative precondition rules it out."""
        values = args + self.constants
        for i, j, positive in self.equalities:
            if (values[i] == values[j]) != positive:
                return None
        init = self.grounder.init
        for pred, get in self.static_neg:
            if (pred, get(values)) in init:
                return None
        name = " ".join((self.schema.name, *args))
        return _Instance(name, self.schema.name, args,
                         tuple({(p, get(values)): None for p, get in self.pre_pos}),
                         tuple({(p, get(values)): None for p, get in self.pre_neg}),
                         tuple({(p, get(values)): None for p, get in self.add}),
                         tuple({(p, get(values)): None for p, get in self.delete}),
                         self._cost(values, name))

    def _cost(self, values: tuple[str, ...], name: str) -> int:
        cost = self.schema.cost
        if cost is None:
            return self.grounder.domain.default_cost
        if isinstance(cost, int):
            return cost
        assert isinstance(cost, FunctionTerm) and self.cost_term is not None
        key = (cost.name, self.cost_term[1](values))
        value = self.grounder.values.get(key)
        if value is None:
            raise PDDLValidationError(
                f"the cost of '{name}' is {fact_name(key)}, which {self.grounder.problem.source} does not "
                "define in its :init", cost.pos.file, cost.pos.line, cost.pos.column)
        if value < 0:
            raise PDDLValidationError(f"the cost of '{name}' is negative ({fact_name(key)} = {value})",
                                      self.grounder.problem.source, 0, 0)
        return value


Binds = tuple[tuple[int, str, "set[str]", bool], ...]
# A test run as soon as its variables are bound: ("eq", a, b, positive) over variables or
# constants, or ("static", predicate, terms) for a negative precondition on a static predicate.
Test = tuple[Any, ...]


@dataclass(frozen=True, slots=True)
class _Step:
    """One positive precondition atom in a join plan, matched against reached facts.

    `key_terms` give the lookup key (constants, or variables bound by earlier steps) for the
    index of `predicate` on `key_positions`; `binds` are the other positions: (position,
    variable, objects allowed by its type, whether this position first binds it in this atom);
    `tests` are the equalities and static negative preconditions this step completes.
    """

    predicate: str
    key_positions: tuple[int, ...]
    key_terms: tuple[tuple[bool, str], ...]
    binds: Binds
    tests: tuple[Test, ...]


@dataclass(frozen=True, slots=True)
class _Trigger:
    """Join plan of schema `schema` for when the fact just taken matches its precondition `atom`."""

    schema: int
    atom: Atom
    constants: tuple[tuple[int, str], ...]
    binds: Binds
    tests: tuple[Test, ...]
    steps: tuple[_Step, ...]


def _bind(args: tuple[str, ...], binds: Binds, binding: dict[str, str]) -> dict[str, str] | None:
    """`binding` extended by matching a fact's `args` at the `binds` positions, or None on a clash."""
    new = dict(binding)
    for i, var, allowed, first in binds:
        value = args[i]
        if first:
            if value not in allowed:
                return None
            new[var] = value
        elif new[var] != value:
            return None
    return new


def _passes(tests: tuple[Test, ...], binding: dict[str, str], init: frozenset[Fact]) -> bool:
    for test in tests:
        if test[0] == "eq":
            _, a, b, positive = test
            if (binding.get(a, a) == binding.get(b, b)) != positive:
                return False
        elif (test[1], tuple([binding.get(t, t) for t in test[2]])) in init:
            return False
    return True


class _Grounder:
    """Relaxed reachability as Fast Downward's translator computes it: a queue of facts.

    Each reached fact is taken from the queue once; for every positive precondition atom it
    matches, the other positive preconditions are joined against the facts taken so far (itself
    included), through indexes keyed on the argument positions a join step already knows. An
    instantiation is found when its last precondition fact is taken, so the work follows the size
    of the output, not rounds times everything reached. Equalities and negative preconditions on
    static predicates prune a partial binding as soon as their variables are bound.
    """

    def __init__(self, domain: Domain, problem: Problem) -> None:
        self.domain = domain
        self.problem = problem
        self.objects = objects_by_type(domain, problem)
        self.allowed = {t: set(objs) for t, objs in self.objects.items()}
        self.init: frozenset[Fact] = frozenset((a.predicate, a.args) for a in problem.init)
        changing = {atom.predicate for a in domain.actions for atom in (*a.add_effects, *a.del_effects)}
        self.static = {p.name for p in domain.predicates} - changing
        self.values = {(f.term.name, f.term.args): f.value for f in problem.numeric_init}
        self.schemas = domain.actions
        self.templates = [_Template(a, self) for a in self.schemas]
        self.positives = [tuple(dict.fromkeys(lit.atom for lit in a.precondition
                                              if lit.positive and lit.atom.predicate != EQUALITY))
                          for a in self.schemas]
        self.free = [[p for p in a.parameters if not any(p.name in atom.args for atom in pos)]
                     for a, pos in zip(self.schemas, self.positives)]
        # triggers[predicate][constant positions][constant values] -> the join plans whose
        # precondition has those constants there: a fact meets only its own (on petri-net-alignment
        # each of 513 schemas has its own constants, and testing every trigger of the predicate
        # against every fact took half of the grounding time)
        self.triggers: dict[str, dict[tuple[int, ...], dict[tuple[str, ...], list[_Trigger]]]] = defaultdict(dict)
        # indexes[predicate][key positions][key values] -> the argument tuples taken so far
        self.indexes: dict[str, dict[tuple[int, ...], dict[tuple[str, ...], list[tuple[str, ...]]]]] = (
            defaultdict(dict))
        for k in range(len(self.schemas)):
            for atom in self.positives[k]:
                trig = self._plan(k, atom)
                positions = tuple(i for i, _ in trig.constants)
                by_values = self.triggers[atom.predicate].setdefault(positions, {})
                by_values.setdefault(tuple(c for _, c in trig.constants), []).append(trig)

    def _binds(self, atom: Atom, bound: set[str], types: dict[str, str]) -> Binds:
        """The positions of `atom` that are not keys: first occurrences bind, repeats compare."""
        out = []
        seen: set[str] = set()
        for i, term in enumerate(atom.args):
            if term.startswith("?") and term not in bound:
                out.append((i, term, self.allowed[types[term]], term not in seen))
                seen.add(term)
        return tuple(out)

    def _tests(self, k: int, before: set[str], after: set[str]) -> tuple[Test, ...]:
        """The tests of schema `k` whose variables are all bound in `after` but not in `before`."""
        tests: list[Test] = []
        for lit in self.schemas[k].precondition:
            if lit.positive and lit.atom.predicate != EQUALITY:
                continue
            if not lit.positive and lit.atom.predicate != EQUALITY and lit.atom.predicate not in self.static:
                continue
            variables = {t for t in lit.atom.args if t.startswith("?")}
            if variables <= after and not variables <= before:
                if lit.atom.predicate == EQUALITY:
                    tests.append(("eq", lit.atom.args[0], lit.atom.args[1], lit.positive))
                else:
                    tests.append(("static", lit.atom.predicate, lit.atom.args))
        return tuple(tests)

    def _plan(self, k: int, trigger: Atom) -> _Trigger:
        """Greedy join order: next the atom with most known positions, then fewest new variables."""
        types = {p.name: p.type for p in self.schemas[k].parameters}
        binds = self._binds(trigger, set(), types)
        bound = {t for t in trigger.args if t.startswith("?")}
        tests = self._tests(k, set(), bound)
        rest = [a for a in self.positives[k] if a is not trigger]
        steps: list[_Step] = []
        while rest:
            best = max(rest, key=lambda a: (sum(1 for t in a.args if t in bound or not t.startswith("?")),
                                            -len(set(a.args) - bound)))
            rest.remove(best)
            keys = tuple(i for i, t in enumerate(best.args) if t in bound or not t.startswith("?"))
            key_terms = tuple((best.args[i].startswith("?"), best.args[i]) for i in keys)
            after = bound | {t for t in best.args if t.startswith("?")}
            steps.append(_Step(best.predicate, keys, key_terms, self._binds(best, bound, types),
                               self._tests(k, bound, after)))
            self.indexes[best.predicate].setdefault(keys, {})
            bound = after
        constants = tuple((i, t) for i, t in enumerate(trigger.args) if not t.startswith("?"))
        return _Trigger(k, trigger, constants, binds, tests, tuple(steps))

    def explore(self) -> _Explored:
        reached: set[Fact] = set(self.init)
        queue: list[Fact] = list(self.init)
        instances: dict[tuple[int, tuple[str, ...]], _Instance | None] = {}

        def emit(k: int, binding: dict[str, str]) -> None:
            params = self.schemas[k].parameters
            for full in self._complete(self.free[k], 0, binding):
                args = tuple([full[p.name] for p in params])
                key = (k, args)
                if key in instances:
                    continue
                inst = instances[key] = self.templates[k].instantiate(args)
                if inst is not None:
                    for fact in inst.add:
                        if fact not in reached:
                            reached.add(fact)
                            queue.append(fact)

        for k, pos in enumerate(self.positives):
            if not pos:
                emit(k, {})
        head = 0
        while head < len(queue):
            pred, args = queue[head]
            head += 1
            for keys, index in self.indexes.get(pred, {}).items():
                index.setdefault(tuple([args[i] for i in keys]), []).append(args)
            for positions, by_values in self.triggers.get(pred, {}).items():
                for trig in by_values.get(tuple([args[i] for i in positions]), ()):
                    binding = _bind(args, trig.binds, {})
                    if binding is not None and _passes(trig.tests, binding, self.init):
                        self._join(trig, 0, binding, emit)
        ordered = tuple(sorted((i for i in instances.values() if i is not None), key=lambda i: i.name))
        return _Explored(frozenset(reached), ordered, self.init, self.problem.goal)

    def _join(self, trig: _Trigger, s: int, binding: dict[str, str],
              emit: Callable[[int, dict[str, str]], None]) -> None:
        if s == len(trig.steps):
            emit(trig.schema, binding)
            return
        step = trig.steps[s]
        key = tuple([binding[t] if var else t for var, t in step.key_terms])
        for args in self.indexes[step.predicate][step.key_positions].get(key, ()):
            new = _bind(args, step.binds, binding)
            if new is not None and (not step.tests or _passes(step.tests, new, self.init)):
                self._join(trig, s + 1, new, emit)

    def _complete(self, free: list[Parameter], i: int, binding: dict[str, str]) -> Iterator[dict[str, str]]:
        """Extend `binding` over the parameters no positive precondition binds, by their types.

        A type without objects gives no instantiation at all. (This used to `del` a key it had
        never set, a KeyError on organic-synthesis-split, whose schemas have such parameters.)
        """
        if i == len(free):
            yield binding
            return
        p = free[i]
        for obj in self.objects[p.type]:
            yield from self._complete(free, i + 1, {**binding, p.name: obj})


def _build(explored: _Explored, index: dict[Fact, int], atoms: tuple[str, ...],
           domain: Domain, problem: Problem) -> Task:
    bits = {f: 1 << i for f, i in index.items()}

    def mask(facts: tuple[Fact, ...] | frozenset[Fact]) -> int:
        """The bitset of `facts` (distinct, as `_Template.instantiate` makes them); facts
        without a number (never reached, so never true) add nothing."""
        return sum(map(bits.get, facts, repeat(0)))

    actions = tuple(
        GroundAction(inst.name, inst.schema, inst.args, mask(inst.pre_pos), mask(inst.pre_neg),
                     mask(inst.add), mask(inst.delete), inst.cost)
        for inst in explored.instances
    )
    goal_pos = mask(tuple({(l.atom.predicate, l.atom.args): None for l in explored.goal if l.positive}))
    goal_neg = mask(tuple({(l.atom.predicate, l.atom.args): None for l in explored.goal if not l.positive}))
    fluents = 0
    for a in actions:
        fluents |= a.add | a.delete
    return Task(atoms, mask(explored.init), goal_pos, goal_neg, actions, fluents, domain, problem)


def _numbering(*explored: _Explored) -> tuple[dict[Fact, int], tuple[str, ...]]:
    facts: set[Fact] = set()
    for e in explored:
        facts |= e.reached
        facts.update((l.atom.predicate, l.atom.args) for l in e.goal if l.positive)
    ordered = sorted(facts, key=lambda f: (f[0], f[1]))
    return {f: i for i, f in enumerate(ordered)}, tuple(fact_name(f) for f in ordered)


def ground(domain: Domain, problem: Problem) -> Task:
    """Ground `problem` in `domain`; atoms and actions are sorted by name (deterministic)."""
    explored = _Grounder(domain, problem).explore()
    index, atoms = _numbering(explored)
    return _build(explored, index, atoms, domain, problem)


def ground_pair(robot: Domain, human: Domain, problem: Problem) -> tuple[Task, Task]:
    """Ground one problem in both models with ONE atom numbering, so their states compare.

    Each task's `fluent_mask` stays its own; distances use the union (atoms either model changes).
    """
    er = _Grounder(robot, problem).explore()
    eh = _Grounder(human, problem).explore()
    index, atoms = _numbering(er, eh)
    return _build(er, index, atoms, robot, problem), _build(eh, index, atoms, human, problem)


def instantiate(domain: Domain, problem: Problem, schema_name: str, args: tuple[str, ...]) -> tuple[
        tuple[str, ...], tuple[str, ...], str | None]:
    """Ground one named action without reachability, for explaining why a plan step fails.

    Returns (positive precondition atoms, negative precondition atoms, fault) where fault says
    why the step cannot be an action at all (unknown schema, arity, object, type, equality).
    """
    schema = domain.action(schema_name)
    if schema is None:
        return (), (), f"unknown action '{schema_name}'"
    if len(args) != len(schema.parameters):
        return (), (), (f"action '{schema_name}' takes {len(schema.parameters)} argument(s), "
                        f"got {len(args)}")
    objects = objects_by_type(domain, problem)
    known = set(objects["object"])
    binding: dict[str, str] = {}
    for p, a in zip(schema.parameters, args):
        if a not in known:
            return (), (), f"unknown object '{a}'"
        if a not in objects[p.type]:
            return (), (), f"object '{a}' is not of type '{p.type}' (parameter {p.name} of '{schema_name}')"
        binding[p.name] = a
    pos: list[str] = []
    neg: list[str] = []
    for lit in schema.precondition:
        ground_args = _substitute(lit.atom.args, binding)
        if lit.atom.predicate == EQUALITY:
            if (ground_args[0] == ground_args[1]) != lit.positive:
                return (), (), f"precondition {_show(lit, ground_args)} does not hold"
            continue
        (pos if lit.positive else neg).append(fact_name((lit.atom.predicate, ground_args)))
    return tuple(pos), tuple(neg), None


def _show(lit: Literal, args: tuple[str, ...]) -> str:
    text = fact_name((lit.atom.predicate, args))
    return text if lit.positive else f"(not {text})"
