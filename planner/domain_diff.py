"""A readable difference between two versions of a domain (typically base M_H and edited M_H).

Researchers review what a questionnaire did to the human model before using it, so the diff has
two faces: the unified diff of both domains as printed PDDL (what a reviewer reads in a code
review, and exactly the files that will be stored), and a structured summary per action schema
(preconditions, effects and cost added or removed, schemas added or removed) plus any change in
requirements, types, constants, predicates or functions. Both are computed from the models, not
from the source texts, so comments and layout of the original files never show up as changes.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

from planner.pddl.model import Action, Domain
from planner.pddl.printer import cost_text, print_domain, typed_text


@dataclass(frozen=True)
class ActionChange:
    """How one schema present in both domains differs. Literals print as PDDL text."""

    name: str
    added_preconditions: tuple[str, ...] = ()
    removed_preconditions: tuple[str, ...] = ()
    added_effects: tuple[str, ...] = ()
    removed_effects: tuple[str, ...] = ()
    old_cost: str | None = None      # set (with new_cost) only when the cost changed
    new_cost: str | None = None
    old_parameters: str | None = None  # set (with new_parameters) only when the parameters changed
    new_parameters: str | None = None

    def lines(self) -> list[str]:
        out = [f"{self.name}: + precondition {t}" for t in self.added_preconditions]
        out += [f"{self.name}: - precondition {t}" for t in self.removed_preconditions]
        out += [f"{self.name}: + effect {t}" for t in self.added_effects]
        out += [f"{self.name}: - effect {t}" for t in self.removed_effects]
        if self.old_cost != self.new_cost:
            out.append(f"{self.name}: cost {self.old_cost} -> {self.new_cost}")
        if self.old_parameters != self.new_parameters:
            out.append(f"{self.name}: parameters ({self.old_parameters}) -> ({self.new_parameters})")
        return out


@dataclass(frozen=True)
class DomainDiff:
    added_actions: tuple[str, ...]
    removed_actions: tuple[str, ...]
    changed_actions: tuple[ActionChange, ...]
    other: tuple[str, ...]           # changes outside the actions, one line each
    unified: str                     # unified diff of the printed domains ("" when identical)

    @property
    def identical(self) -> bool:
        return not (self.added_actions or self.removed_actions or self.changed_actions or self.other)

    def summary_lines(self) -> list[str]:
        """One line per change, in domain order: what a researcher reads first."""
        out = list(self.other)
        out += [f"- action {n}" for n in self.removed_actions]
        out += [f"+ action {n}" for n in self.added_actions]
        for change in self.changed_actions:
            out.extend(change.lines())
        return out

    def as_json(self) -> dict[str, object]:
        return {
            "identical": self.identical,
            "added_actions": list(self.added_actions),
            "removed_actions": list(self.removed_actions),
            "changed_actions": [
                {"name": c.name, "added_preconditions": list(c.added_preconditions),
                 "removed_preconditions": list(c.removed_preconditions),
                 "added_effects": list(c.added_effects), "removed_effects": list(c.removed_effects),
                 "old_cost": c.old_cost, "new_cost": c.new_cost,
                 "old_parameters": c.old_parameters, "new_parameters": c.new_parameters}
                for c in self.changed_actions
            ],
            "other": list(self.other),
            "unified": self.unified,
        }


def diff_domains(old: Domain, new: Domain, *, old_label: str = "a/domain.pddl",
                 new_label: str = "b/domain.pddl", context: int = 3) -> DomainDiff:
    """Compare `old` and `new`; labels name the two sides in the unified diff's header."""
    old_text, new_text = print_domain(old), print_domain(new)
    unified = "".join(difflib.unified_diff(old_text.splitlines(keepends=True), new_text.splitlines(keepends=True),
                                           fromfile=old_label, tofile=new_label, n=context))
    old_names = [a.name for a in old.actions]
    new_names = [a.name for a in new.actions]
    added = tuple(n for n in new_names if n not in old_names)
    removed = tuple(n for n in old_names if n not in new_names)
    changed = []
    for a in old.actions:
        b = new.action(a.name)
        if b is not None and a != b:
            changed.append(_action_change(a, b))
    return DomainDiff(added, removed, tuple(changed), tuple(_other_changes(old, new)), unified)


def _action_change(a: Action, b: Action) -> ActionChange:
    pre_a, pre_b = [str(x) for x in a.precondition], [str(x) for x in b.precondition]
    eff_a, eff_b = _effects(a), _effects(b)
    cost_changed = a.cost != b.cost
    params_changed = a.parameters != b.parameters
    return ActionChange(
        a.name,
        added_preconditions=tuple(x for x in pre_b if x not in pre_a),
        removed_preconditions=tuple(x for x in pre_a if x not in pre_b),
        added_effects=tuple(x for x in eff_b if x not in eff_a),
        removed_effects=tuple(x for x in eff_a if x not in eff_b),
        old_cost=cost_text(a.cost) if cost_changed else None,
        new_cost=cost_text(b.cost) if cost_changed else None,
        old_parameters=typed_text(a.parameters) if params_changed else None,
        new_parameters=typed_text(b.parameters) if params_changed else None,
    )


def _effects(a: Action) -> list[str]:
    return [str(x) for x in a.add_effects] + [f"(not {x})" for x in a.del_effects]


def _other_changes(old: Domain, new: Domain) -> list[str]:
    out: list[str] = []
    if old.name != new.name:
        out.append(f"domain name {old.name} -> {new.name}")
    sections = (
        ("requirement", old.requirements, new.requirements, str),
        ("type", old.types, new.types, lambda t: f"{t.name} - {t.parent}"),
        ("constant", old.constants, new.constants, lambda c: f"{c.name} - {c.type}"),
        ("predicate", old.predicates, new.predicates, lambda p: f"({' '.join((p.name, typed_text(p.parameters))).strip()})"),
        ("function", old.functions, new.functions, lambda f: f"({' '.join((f.name, typed_text(f.parameters))).strip()})"),
    )
    for what, a, b, show in sections:
        shown_a, shown_b = [show(x) for x in a], [show(x) for x in b]  # type: ignore[operator]
        out += [f"- {what} {x}" for x in shown_a if x not in shown_b]
        out += [f"+ {what} {x}" for x in shown_b if x not in shown_a]
    return out
