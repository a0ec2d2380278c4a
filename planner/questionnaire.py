"""A study's questionnaire: questions, their two options, and the M_H edits each answer implies.

`questionnaire.toml` holds `[[questions]]`, each with `id`, `text`, `kind` (`yes_no` or
`choice`), an optional published `reference_tally`, and exactly two `[[questions.options]]`
with `value`, `label` and `edits` (README.md, "Study packages"). `parse_questionnaire` checks
every key, and that every answer's edits apply to the base M_H, alone and together with any
answer of any other question: answers are aggregated question by question (`planner.aggregate`),
so any combination of them can end up kept. Faults are `StudyError`s naming the file, the
question and the option.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

from planner.edits import EDIT_OPS, Edit, apply_edits
from planner.errors import StudyError
from planner.package_files import no_unknown_keys, string_value
from planner.pddl.model import Domain

__all__ = ["AnswerOption", "Question", "Questionnaire", "answer_edits", "human_schemas", "parse_questionnaire"]

QUESTION_KEYS = {"id", "text", "kind", "options", "reference_tally"}
OPTION_KEYS = {"value", "label", "edits"}
EDIT_KEYS = {"op", "action", "literal", "cost", "pddl"}


@dataclass(frozen=True)
class AnswerOption:
    value: str                  # "yes"/"no" for yes_no; the option id for choice
    label: str                  # shown to participants
    edits: tuple[Edit, ...]


@dataclass(frozen=True)
class Question:
    id: str                     # e.g. "q1"
    text: str
    kind: Literal["yes_no", "choice"]
    options: tuple[AnswerOption, ...]   # exactly two

    def option(self, value: str) -> AnswerOption:
        for o in self.options:
            if o.value == value:
                return o
        raise StudyError(f"question '{self.id}' has no option '{value}'")


@dataclass(frozen=True)
class Questionnaire:
    """The checked questions, in file order, and the published answer counts some of them carry."""

    questions: tuple[Question, ...]
    # question id -> option value -> count, for the questions with a `reference_tally`.
    reference_tally: Mapping[str, Mapping[str, int]]


def parse_questionnaire(data: Mapping[str, Any], path: Path, human: Domain) -> Questionnaire:
    """The questionnaire in `data` (questionnaire.toml as parsed), checked against the base M_H."""
    no_unknown_keys(data, {"questions"}, str(path))
    raw = data.get("questions", [])
    if not isinstance(raw, list):
        raise StudyError(f"{path}: 'questions' must be an array of tables ([[questions]])")
    questions: list[Question] = []
    reference: dict[str, Mapping[str, int]] = {}
    for n, item in enumerate(raw, start=1):
        question, tally = _question(item, path, n)
        if any(q.id == question.id for q in questions):
            raise StudyError(f"{path}: question id '{question.id}' is used twice")
        questions.append(question)
        if tally is not None:
            reference[question.id] = MappingProxyType(tally)
    _check_edits(questions, path, human)
    return Questionnaire(tuple(questions), MappingProxyType(reference))


def answer_edits(questions: Sequence[Question], answers: Mapping[str, str]) -> tuple[Edit, ...]:
    """The edits of the given answers (question id -> option value), in questionnaire order then
    each option's edit order; questions without an answer contribute none."""
    unknown = set(answers) - {q.id for q in questions}
    if unknown:
        raise StudyError(f"unknown question(s) {', '.join(sorted(unknown))}")
    edits: list[Edit] = []
    for q in questions:
        if q.id in answers:
            edits.extend(q.option(answers[q.id]).edits)
    return tuple(edits)


def human_schemas(questions: Sequence[Question], human: Domain) -> dict[str, int]:
    """Every action schema some M_H of this questionnaire can have, with its parameter count:
    the base M_H's and those an answer adds (what an action mapping may name)."""
    schemas = {a.name: len(a.parameters) for a in human.actions}
    for q in questions:
        for o in q.options:
            added = [e.action for e in o.edits if e.op == "add_action"]
            if added:
                edited = apply_edits(human, o.edits)  # parse_questionnaire checked that they apply
                for name in added:
                    action = edited.action(name)
                    if action is not None:
                        schemas[name] = len(action.parameters)
    return schemas


def _question(item: Any, path: Path, n: int) -> tuple[Question, dict[str, int] | None]:
    if not isinstance(item, dict):
        raise StudyError(f"{path}: question {n} must be a table")
    qid = item.get("id")
    if not isinstance(qid, str) or not qid.strip():
        raise StudyError(f"{path}: question {n}: 'id' must be a non-empty string")
    where = f"{path}: {qid}"
    no_unknown_keys(item, QUESTION_KEYS, where)
    text = string_value(item, "text", where, required=True)
    kind = item.get("kind")
    if kind not in ("yes_no", "choice"):
        raise StudyError(f"{where}: 'kind' must be \"yes_no\" or \"choice\", got {kind!r}")
    raw_options = item.get("options")
    if not isinstance(raw_options, list) or len(raw_options) != 2:
        raise StudyError(f"{where}: needs exactly two [[questions.options]]")
    options = tuple(_option(o, kind, where) for o in raw_options)
    values = [o.value for o in options]
    if len(set(values)) != 2:
        raise StudyError(f"{where}: the two options need different values")
    if kind == "yes_no" and values != ["yes", "no"]:
        raise StudyError(f"{where}: a yes_no question's options are \"yes\" then \"no\", got {values}")
    tally = item.get("reference_tally")
    if tally is not None:
        if not isinstance(tally, dict) or set(tally) - set(values):
            raise StudyError(f"{where}: 'reference_tally' must map option values ({', '.join(values)}) "
                             "to counts")
        if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in tally.values()):
            raise StudyError(f"{where}: 'reference_tally' counts must be non-negative integers")
    return Question(qid, text, kind, options), tally


def _option(item: Any, kind: str, where: str) -> AnswerOption:
    if not isinstance(item, dict):
        raise StudyError(f"{where}: each option must be a table")
    value = item.get("value")
    if not isinstance(value, str) or not value.strip():
        raise StudyError(f"{where}: each option needs a non-empty 'value'")
    where = f"{where} ({value})"
    no_unknown_keys(item, OPTION_KEYS, where)
    label = item.get("label")
    if label is None and kind == "yes_no":
        label = value.capitalize()
    if not isinstance(label, str) or not label.strip():
        raise StudyError(f"{where}: 'label' must be a non-empty string")
    raw_edits = item.get("edits", [])
    if not isinstance(raw_edits, list):
        raise StudyError(f"{where}: 'edits' must be an array of inline tables")
    return AnswerOption(value, label.strip(), tuple(_edit(e, f"{where} edit {k}")
                                                    for k, e in enumerate(raw_edits, start=1)))


def _edit(e: Any, where: str) -> Edit:
    if not isinstance(e, dict):
        raise StudyError(f"{where} must be an inline table such as "
                         "{ op = \"add_precondition\", action = \"a\", literal = \"(p ?x)\" }")
    no_unknown_keys(e, EDIT_KEYS, where)
    if e.get("op") not in EDIT_OPS:
        raise StudyError(f"{where}: 'op' must be one of {', '.join(EDIT_OPS)}, got {e.get('op')!r}")
    if not isinstance(e.get("action"), str):
        raise StudyError(f"{where}: 'action' must be an action schema name")
    try:
        return Edit(op=e["op"], action=e["action"].lower(), literal=e.get("literal"), cost=e.get("cost"),
                    pddl=e.get("pddl"))
    except StudyError as exc:
        raise StudyError(f"{where}: {exc}") from None


def _check_edits(questions: list[Question], path: Path, human: Domain) -> None:
    """Every answer's edits must apply to the base M_H alone, and together with any answer of any
    other question (answers are aggregated independently, so any combination can be kept)."""
    labelled = [(f"{q.id} ({o.value})", o.edits) for q in questions for o in q.options]
    applied: dict[str, Domain] = {}
    for label, edits in labelled:
        try:
            applied[label] = apply_edits(human, edits)
        except StudyError as exc:
            raise StudyError(f"{path}: {label}: {exc}") from None
    for i, q in enumerate(questions):
        for o in q.options:
            first = f"{q.id} ({o.value})"
            for later in questions[i + 1:]:
                for other in later.options:
                    if not other.edits:
                        continue
                    try:
                        apply_edits(applied[first], other.edits)
                    except StudyError as exc:
                        raise StudyError(f"{path}: {later.id} ({other.value}) cannot be combined with "
                                         f"{first}: {exc}") from None
