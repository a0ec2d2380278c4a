"""Ground a domain and problem into a `Task`, keeping only relaxed-reachable atoms and actions.

Reachability is the usual delete-relaxation fixpoint: an action is instantiated once all its
positive preconditions are reachable atoms, and its add effects become reachable. Bindings come
from joining the positive preconditions against the reached atoms (so schemas with many
parameters never enumerate the full cross product); parameters no positive precondition binds
range over the objects of their type. Negative preconditions on static atoms that hold initially,
and violated equalities, prune an instantiation.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass

from planner.errors import PDDLValidationError
from planner.pddl.model import EQUALITY, Action, Atom, Domain, FunctionTerm, Literal, Parameter, Problem
from planner.pddl.parser import is_subtype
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
    types = {"object", *parents}
    return {t: sorted(o for o, ot in everything.items() if is_subtype(ot, t, parents)) for t in types}


def _substitute(args: tuple[str, ...], binding: dict[str, str]) -> tuple[str, ...]:
    return tuple(binding.get(a, a) for a in args)


class _Grounder:
    def __init__(self, domain: Domain, problem: Problem) -> None:
        self.domain = domain
        self.problem = problem
        self.objects = objects_by_type(domain, problem)
        self.allowed = {t: set(objs) for t, objs in self.objects.items()}
        self.init: frozenset[Fact] = frozenset((a.predicate, a.args) for a in problem.init)
        changing = {atom.predicate for a in domain.actions for atom in (*a.add_effects, *a.del_effects)}
        self.static = {p.name for p in domain.predicates} - changing
        self.values = {(f.term.name, f.term.args): f.value for f in problem.numeric_init}

    def explore(self) -> _Explored:
        reached: set[Fact] = set(self.init)
        instances: dict[str, _Instance] = {}
        changed = True
        while changed:
            changed = False
            by_pred: dict[str, list[tuple[str, ...]]] = defaultdict(list)
            for pred, args in reached:
                by_pred[pred].append(args)
            for schema in self.domain.actions:
                for binding in self._bindings(schema, by_pred):
                    args = tuple(binding[p.name] for p in schema.parameters)
                    name = " ".join((schema.name, *args))
                    if name in instances:
                        continue
                    inst = self._instantiate(schema, binding, args, name)
                    if inst is None:
                        continue
                    instances[name] = inst
                    for fact in inst.add:
                        if fact not in reached:
                            reached.add(fact)
                            changed = True
        ordered = tuple(instances[n] for n in sorted(instances))
        return _Explored(frozenset(reached), ordered, self.init, self.problem.goal)

    def _bindings(self, schema: Action, by_pred: dict[str, list[tuple[str, ...]]]) -> Iterator[dict[str, str]]:
        params = {p.name: p for p in schema.parameters}
        positives = [lit.atom for lit in schema.precondition if lit.positive and lit.atom.predicate != EQUALITY]
        order = self._join_order(positives, by_pred)
        free = [p for p in schema.parameters
                if not any(p.name in atom.args for atom in positives)]

        def join(k: int, binding: dict[str, str]) -> Iterator[dict[str, str]]:
            if k == len(order):
                yield from self._complete(free, 0, binding)
                return
            atom = order[k]
            for fact_args in by_pred.get(atom.predicate, ()):
                new = dict(binding)
                ok = True
                for term, value in zip(atom.args, fact_args):
                    if term.startswith("?"):
                        bound = new.get(term)
                        if bound is None:
                            if value not in self.allowed[params[term].type]:
                                ok = False
                                break
                            new[term] = value
                        elif bound != value:
                            ok = False
                            break
                    elif term != value:
                        ok = False
                        break
                if ok:
                    yield from join(k + 1, new)

        yield from join(0, {})

    def _complete(self, free: list[Parameter], i: int, binding: dict[str, str]) -> Iterator[dict[str, str]]:
        if i == len(free):
            yield binding
            return
        p = free[i]
        for obj in self.objects[p.type]:
            binding[p.name] = obj
            yield from self._complete(free, i + 1, binding)
        del binding[p.name]

    @staticmethod
    def _join_order(atoms: list[Atom], by_pred: dict[str, list[tuple[str, ...]]]) -> list[Atom]:
        """Greedy: next the atom sharing most variables with those already placed, then the rarest."""
        remaining = list(atoms)
        placed: set[str] = set()
        order: list[Atom] = []
        while remaining:
            best = max(remaining, key=lambda a: (sum(1 for t in a.args if t in placed),
                                                 -len(by_pred.get(a.predicate, ()))))
            remaining.remove(best)
            order.append(best)
            placed.update(t for t in best.args if t.startswith("?"))
        return order

    def _instantiate(self, schema: Action, binding: dict[str, str], args: tuple[str, ...],
                     name: str) -> _Instance | None:
        pre_pos: list[Fact] = []
        pre_neg: list[Fact] = []
        for lit in schema.precondition:
            ground = _substitute(lit.atom.args, binding)
            if lit.atom.predicate == EQUALITY:
                if (ground[0] == ground[1]) != lit.positive:
                    return None
                continue
            fact = (lit.atom.predicate, ground)
            if lit.positive:
                pre_pos.append(fact)
            elif lit.atom.predicate in self.static:
                if fact in self.init:
                    return None
            else:
                pre_neg.append(fact)
        add = tuple(dict.fromkeys((a.predicate, _substitute(a.args, binding)) for a in schema.add_effects))
        delete = tuple(dict.fromkeys((a.predicate, _substitute(a.args, binding)) for a in schema.del_effects))
        return _Instance(name, schema.name, args, tuple(dict.fromkeys(pre_pos)), tuple(dict.fromkeys(pre_neg)),
                         add, delete, self._cost(schema, binding, name))

    def _cost(self, schema: Action, binding: dict[str, str], name: str) -> int:
        cost = schema.cost
        if cost is None:
            return self.domain.default_cost
        if isinstance(cost, int):
            return cost
        assert isinstance(cost, FunctionTerm)
        key = (cost.name, _substitute(cost.args, binding))
        value = self.values.get(key)
        if value is None:
            raise PDDLValidationError(
                f"the cost of '{name}' is {fact_name(key)}, which {self.problem.source} does not define "
                "in its :init", cost.pos.file, cost.pos.line, cost.pos.column)
        if value < 0:
            raise PDDLValidationError(f"the cost of '{name}' is negative ({fact_name(key)} = {value})",
                                      self.problem.source, 0, 0)
        return value


def _build(explored: _Explored, index: dict[Fact, int], atoms: tuple[str, ...],
           domain: Domain, problem: Problem) -> Task:
    def mask(facts: tuple[Fact, ...] | frozenset[Fact]) -> int:
        m = 0
        for f in facts:
            i = index.get(f)
            if i is not None:
                m |= 1 << i
        return m

    actions = tuple(
        GroundAction(inst.name, inst.schema, inst.args, mask(inst.pre_pos), mask(inst.pre_neg),
                     mask(inst.add), mask(inst.delete), inst.cost)
        for inst in explored.instances
    )
    goal_pos = mask(tuple((l.atom.predicate, l.atom.args) for l in explored.goal if l.positive))
    goal_neg = mask(tuple((l.atom.predicate, l.atom.args) for l in explored.goal if not l.positive))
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
