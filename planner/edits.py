"""Structured edits of an action model, and applying them to a `Domain`.

A questionnaire answer means "the human expects this action to look different": one more or one
fewer precondition or effect, another cost, an action that exists or does not. Writing those as
data (instead of shipping one human model per combination of answers) lets a study validate every
answer against the model when it loads, aggregate answers from many participants, and show the
researcher exactly what changed.

Edits are checked strictly, because a silent no-op would make a question's answer meaningless:
adding a precondition or effect that is already there, removing one that is not, or naming an
unknown action is an error. Literal and action texts are parsed with the project's PDDL parser in
the context of the action they edit, so an unknown predicate, a wrong arity or an undefined
variable is reported exactly as in a domain file. `apply_edits` returns a new `Domain`; the input
is never changed.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Literal as TypingLiteral
from typing import get_args

from planner.errors import PDDLError, StudyError
from planner.pddl.model import TOTAL_COST, Action, Domain, Literal, Parameter
from planner.pddl.parser import parse_domain
from planner.pddl.printer import print_domain, typed_text

EditOp = TypingLiteral["add_precondition", "remove_precondition", "add_effect", "remove_effect",
                       "set_cost", "add_action", "remove_action"]
EDIT_OPS: tuple[str, ...] = get_args(EditOp)
LITERAL_OPS = frozenset({"add_precondition", "remove_precondition", "add_effect", "remove_effect"})


@dataclass(frozen=True)
class Edit:
    """One change to one action schema. Which optional field is required depends on `op`:
    `literal` for the four precondition/effect ops, `cost` for set_cost, `pddl` for add_action."""

    op: EditOp
    action: str                 # action schema name, lower-case
    literal: str | None = None  # PDDL text for pre/effect ops, e.g. "(not (squeezingleft ?x))"
    cost: int | None = None     # for set_cost
    pddl: str | None = None     # for add_action: the whole "(:action ...)" text

    def __post_init__(self) -> None:
        if self.op not in EDIT_OPS:
            raise StudyError(f"unknown edit op '{self.op}'; expected one of {', '.join(EDIT_OPS)}")
        if not self.action or self.action != self.action.lower():
            raise StudyError(f"edit {self.op}: the action name must be lower-case and non-empty, "
                             f"got '{self.action}'")
        if self.op in LITERAL_OPS and not (self.literal and self.literal.strip()):
            raise StudyError(f"edit {self.op} on '{self.action}' needs a 'literal'")
        if self.op == "set_cost" and (not isinstance(self.cost, int) or isinstance(self.cost, bool)
                                      or self.cost < 0):
            raise StudyError(f"edit set_cost on '{self.action}' needs a non-negative integer 'cost'")
        if self.op == "add_action" and not (self.pddl and self.pddl.strip()):
            raise StudyError(f"edit add_action '{self.action}' needs the action's 'pddl' text")

    def describe(self) -> str:
        """One line a researcher reads, e.g. "accelerate: add precondition (not (slow ?x))"."""
        what = self.op.replace("_", " ")
        if self.op in LITERAL_OPS:
            return f"{self.action}: {what} {' '.join((self.literal or '').split())}"
        if self.op == "set_cost":
            return f"{self.action}: set cost to {self.cost}"
        return f"{what} {self.action}"


def apply_edits(domain: Domain, edits: Iterable[Edit]) -> Domain:
    """`domain` with `edits` applied in order; raises `StudyError` naming the faulty edit."""
    for edit in edits:
        domain = apply_edit(domain, edit)
    return domain


def apply_edit(domain: Domain, edit: Edit) -> Domain:
    """One edit; see the module docstring for what counts as an error."""
    if edit.op == "add_action":
        return _add_action(domain, edit)
    action = domain.action(edit.action)
    if action is None:
        raise StudyError(f"{edit.describe()}: the model '{domain.name}' has no action '{edit.action}'")
    if edit.op == "remove_action":
        return replace(domain, actions=tuple(a for a in domain.actions if a.name != edit.action))
    if edit.op == "set_cost":
        if not any(f.name == TOTAL_COST for f in domain.functions):
            raise StudyError(f"{edit.describe()}: the model '{domain.name}' declares no (total-cost); "
                             "add :action-costs and (:functions (total-cost)) first")
        return _replace_action(domain, replace(action, cost=edit.cost))
    literal = parse_literal(domain, action, edit.literal or "", edit.describe())
    return _replace_action(domain, _edit_literal(action, edit, literal))


def _edit_literal(action: Action, edit: Edit, literal: Literal) -> Action:
    text = str(literal)
    if edit.op in ("add_precondition", "remove_precondition"):
        present = literal in action.precondition
        if edit.op == "add_precondition":
            if present:
                raise StudyError(f"{edit.describe()}: {text} is already a precondition of '{action.name}'")
            return replace(action, precondition=(*action.precondition, literal))
        if not present:
            raise StudyError(f"{edit.describe()}: {text} is not a precondition of '{action.name}'")
        return replace(action, precondition=tuple(p for p in action.precondition if p != literal))
    if literal.atom.predicate == "=":
        raise StudyError(f"{edit.describe()}: '=' cannot be an effect")
    field_name = "add_effects" if literal.positive else "del_effects"
    current = getattr(action, field_name)
    present = literal.atom in current
    if edit.op == "add_effect":
        if present:
            raise StudyError(f"{edit.describe()}: {text} is already an effect of '{action.name}'")
        return replace(action, **{field_name: (*current, literal.atom)})
    if not present:
        raise StudyError(f"{edit.describe()}: {text} is not an effect of '{action.name}'")
    return replace(action, **{field_name: tuple(a for a in current if a != literal.atom)})


def _replace_action(domain: Domain, action: Action) -> Domain:
    return replace(domain, actions=tuple(action if a.name == action.name else a for a in domain.actions))


def _add_action(domain: Domain, edit: Edit) -> Domain:
    if domain.action(edit.action) is not None:
        raise StudyError(f"{edit.describe()}: the model '{domain.name}' already has an action "
                         f"'{edit.action}' (remove it first to redefine it)")
    action = parse_action(domain, edit.pddl or "", edit.describe())
    if action.name != edit.action:
        raise StudyError(f"{edit.describe()}: the pddl text defines '{action.name}', not '{edit.action}'")
    return replace(domain, actions=(*domain.actions, action))


def parse_literal(domain: Domain, action: Action, text: str, where: str) -> Literal:
    """Parse one literal in the scope of `action`'s parameters and `domain`'s vocabulary."""
    return _parse_literal(_vocabulary(domain), action.name, action.parameters, " ".join(text.split()), where)


def parse_action(domain: Domain, text: str, where: str) -> Action:
    """Parse one `(:action ...)` against `domain`'s types, constants, predicates and functions."""
    return _parse_action(_vocabulary(domain), text.strip(), where)


@dataclass(frozen=True)
class _Vocabulary:
    """The part of a domain an edit's text is checked against (hashable, for the parse caches)."""

    header: str


def _vocabulary(domain: Domain) -> _Vocabulary:
    skeleton = replace(domain, actions=())
    text = print_domain(skeleton)
    return _Vocabulary(text[: text.rstrip().rfind(")")])


@lru_cache(maxsize=4096)
def _parse_literal(vocab: _Vocabulary, action_name: str, parameters: tuple[Parameter, ...], text: str,
                   where: str) -> Literal:
    if not text.startswith("(") or text.startswith("(and"):
        raise StudyError(f"{where}: expected one literal such as '(p ?x)' or '(not (p ?x))', got '{text}'")
    body = f"(:action {_PROBE} :parameters ({typed_text(parameters)}) :precondition (and {text}))"
    action = _parse_in(vocab, body, where, text, action_name)
    if len(action.precondition) != 1:
        raise StudyError(f"{where}: expected exactly one literal, got '{text}'")
    return action.precondition[0]


@lru_cache(maxsize=1024)
def _parse_action(vocab: _Vocabulary, text: str, where: str) -> Action:
    if not text.startswith("(:action"):
        raise StudyError(f"{where}: the pddl text must be one '(:action NAME ...)' block")
    return _parse_in(vocab, text, where, text, None)


_PROBE = "edit-literal-probe"


def _parse_in(vocab: _Vocabulary, body: str, where: str, shown: str, action_name: str | None) -> Action:
    """Parse `body` (an action block) appended to the domain skeleton; report errors in `body`'s
    own line/column, since the skeleton is not something the user wrote."""
    offset = vocab.header.count("\n") + 1
    text = f"{vocab.header}\n{body}\n)"
    try:
        domain = parse_domain(text, "<edit>")
    except PDDLError as exc:
        line = exc.line - offset
        where_in = f" (line {line}, column {exc.column} of the edit's text)" if line > 0 and "\n" in shown else ""
        message = exc.message if action_name is None else exc.message.replace(_PROBE, action_name)
        raise StudyError(f"{where}: {message}{where_in}") from None
    if len(domain.actions) != 1:
        raise StudyError(f"{where}: expected one action, found {len(domain.actions)}")
    return domain.actions[0]
