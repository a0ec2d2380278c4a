"""Print a `Domain` or `Problem` back to PDDL text.

Why: edited human models (questionnaire answers applied to M_H) must be shown to researchers,
diffed, stored and handed to external planners as ordinary PDDL. The contract is the round trip:
`parse(print(m)) == m` for every model the parser accepts (source positions are not part of a
model's equality). Order is preserved everywhere (types, literals, objects, facts) because the
model's tuples compare in order; consecutive items of one type are grouped only where that does
not change the parsed order (`a b - t` reads back as `a - t b - t`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from planner.pddl.model import (
    OBJECT,
    TOTAL_COST,
    Action,
    Cost,
    Domain,
    Literal,
    Parameter,
    Problem,
    TypeDef,
)

INDENT = "  "


def print_domain(domain: Domain) -> str:
    """The PDDL text of `domain`, one section per block, one literal per line in actions."""
    lines = [f"(define (domain {domain.name})"]
    if domain.requirements:
        lines.append(f"{INDENT}(:requirements {' '.join(domain.requirements)})")
    if domain.types:
        lines.append(f"{INDENT}(:types {_typed_types(domain.types)})")
    if domain.constants:
        lines.append(f"{INDENT}(:constants {typed_text(domain.constants)})")
    if domain.predicates:
        lines.append(f"{INDENT}(:predicates")
        lines.extend(f"{INDENT * 2}({_signature(p.name, p.parameters)})" for p in domain.predicates)
        lines[-1] += ")"
    if domain.functions:
        lines.append(f"{INDENT}(:functions")
        lines.extend(f"{INDENT * 2}({_signature(f.name, f.parameters)}) - number" for f in domain.functions)
        lines[-1] += ")"
    for action in domain.actions:
        lines.append("")
        lines.extend(print_action(action, indent=INDENT).splitlines())
    lines.append(")")
    return "\n".join(lines) + "\n"


def print_action(action: Action, indent: str = "") -> str:
    """One `(:action ...)` block; also the text `add_action` edits carry."""
    inner = indent + INDENT
    lines = [f"{indent}(:action {action.name}",
             f"{inner}:parameters ({typed_text(action.parameters)})"]
    if action.precondition:
        lines.append(f"{inner}:precondition")
        lines.extend(_conjunction([str(lit) for lit in action.precondition], inner + INDENT))
    effects = [str(a) for a in action.add_effects]
    effects += [str(Literal(a, positive=False)) for a in action.del_effects]
    if action.cost is not None:
        effects.append(f"(increase ({TOTAL_COST}) {action.cost})")
    lines.append(f"{inner}:effect")
    lines.extend(_conjunction(effects, inner + INDENT))
    lines[-1] += ")"
    return "\n".join(lines)


def print_problem(problem: Problem) -> str:
    """The PDDL text of `problem`."""
    lines = [f"(define (problem {problem.name})",
             f"{INDENT}(:domain {problem.domain_name})"]
    if problem.objects:
        lines.append(f"{INDENT}(:objects")
        lines.extend(f"{INDENT * 2}{group}" for group in _typed_groups(problem.objects))
        lines[-1] += ")"
    lines.append(f"{INDENT}(:init")
    facts = [str(a) for a in problem.init]
    facts += [f"(= {fact.term} {fact.value})" for fact in problem.numeric_init]
    lines.extend(f"{INDENT * 2}{f}" for f in facts)
    lines[-1] += ")"
    lines.append(f"{INDENT}(:goal")
    lines.extend(_conjunction([str(lit) for lit in problem.goal], INDENT * 2))
    lines[-1] += ")"
    if problem.metric is not None:
        # The model keeps the metric as "minimize (total-cost)", the only one the parser accepts.
        lines.append(f"{INDENT}(:metric {problem.metric})")
    lines.append(")")
    return "\n".join(lines) + "\n"


def _conjunction(items: Sequence[str], indent: str) -> list[str]:
    """`(and a b)` over lines; a single item prints bare, none prints `(and)`."""
    if not items:
        return [f"{indent}(and)"]
    if len(items) == 1:
        return [f"{indent}{items[0]}"]
    out = [f"{indent}(and {items[0]}"]
    out.extend(f"{indent}     {item}" for item in items[1:])
    out[-1] += ")"
    return out


def _signature(name: str, parameters: Sequence[Parameter]) -> str:
    typed = typed_text(parameters)
    return f"{name} {typed}" if typed else name


def typed_text(items: Iterable[Parameter]) -> str:
    """A typed name list as PDDL writes it: `?x ?y - block ?z`."""
    return " ".join(_typed_groups(items))


def _typed_groups(items: Iterable[Parameter]) -> list[str]:
    """`?x ?y - block ?z` for consecutive names of one type; trailing `object` names print bare."""
    groups: list[tuple[str, list[str]]] = []
    for item in items:
        if groups and groups[-1][0] == item.type:
            groups[-1][1].append(item.name)
        else:
            groups.append((item.type, [item.name]))
    out = []
    for k, (type_name, names) in enumerate(groups):
        joined = " ".join(names)
        # Bare names take the type of the next "- t", so only a final object group may be bare.
        bare = type_name == OBJECT and k == len(groups) - 1
        out.append(joined if bare else f"{joined} - {type_name}")
    return out


def _typed_types(types: Iterable[TypeDef]) -> str:
    return typed_text(Parameter(t.name, t.parent) for t in types)


def cost_text(cost: Cost | None) -> str:
    """How a cost reads in a summary: `3`, `(road-length ?a ?b)` or `none`."""
    return "none" if cost is None else str(cost)
