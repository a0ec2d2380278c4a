"""What a hidden *true* human model implies, for pilots with simulated participants.

A pilot gives each simulated participant a true M_H* and asks afterwards whether the study, as
designed, recovered it. Two questions need answering from the models alone:

- Which answer of each question does M_H* imply? An option's meaning is the set of elementary
  changes its edits make to the base M_H (one line per added or removed precondition or effect,
  changed cost, added or removed schema: `planner.domain_diff`'s summary lines). Over the changes
  that any option of the question makes, an option *agrees* with M_H* when it makes exactly the
  ones M_H* has. The implied answer is the one agreeing option; when none or several agree, M_H*
  does not decide the question (None), and a simulated participant answers it at random.
- Which of M_H*'s differences from the base did the aggregated model recover, which did it miss,
  which did it add wrongly, and which could no answer of the questionnaire express at all (a
  researcher learns the questionnaire misses them)?

Comparing changes rather than whole schemas matters because several questions edit the same
schema (the car's q1 and q5 both touch `accelerate`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

from planner.domain_diff import diff_domains
from planner.edits import Edit, apply_edits
from planner.pddl.model import Domain

__all__ = ["EditRecovery", "changes", "edit_recovery", "implied_answers", "option_changes"]


class _Option(Protocol):
    value: str
    edits: tuple[Edit, ...]


class _Question(Protocol):
    id: str

    @property
    def options(self) -> Sequence[_Option]: ...


def changes(base: Domain, other: Domain) -> frozenset[str]:
    """The elementary changes from `base` to `other`, one readable line each."""
    return frozenset(diff_domains(base, other).summary_lines())


def option_changes(base: Domain, question: _Question) -> dict[str, frozenset[str]]:
    """Per option value, the changes its edits make to `base`."""
    return {o.value: changes(base, apply_edits(base, o.edits)) for o in question.options}


def implied_answers(base: Domain, truth: Domain, questions: Iterable[_Question]) -> dict[str, str | None]:
    """Question id -> the option M_H* (`truth`) implies, or None where it does not decide."""
    truth_changes = changes(base, truth)
    out: dict[str, str | None] = {}
    for question in questions:
        per_option = option_changes(base, question)
        touched = frozenset().union(*per_option.values())
        wanted = truth_changes & touched
        agreeing = [value for value, made in per_option.items() if made == wanted]
        out[question.id] = agreeing[0] if len(agreeing) == 1 else None
    return out


@dataclass(frozen=True)
class EditRecovery:
    """How the aggregated M_H compares with the true one, as changes from the base M_H.

    `not_expressible` is the part of `missed` that no answer of any question makes: no number of
    participants could recover it with this questionnaire.
    """

    recovered: tuple[str, ...]
    missed: tuple[str, ...]
    wrongly_added: tuple[str, ...]
    not_expressible: tuple[str, ...]

    @property
    def complete(self) -> bool:
        return not (self.missed or self.wrongly_added)


def edit_recovery(base: Domain, truth: Domain, recovered: Domain,
                  questions: Iterable[_Question]) -> EditRecovery:
    """Compare `recovered` (the aggregated M_H) with `truth` (M_H*), both against `base`."""
    true_changes, got = changes(base, truth), changes(base, recovered)
    expressible: frozenset[str] = frozenset().union(*(made for q in questions
                                                      for made in option_changes(base, q).values()))
    missed = true_changes - got
    return EditRecovery(
        recovered=tuple(sorted(true_changes & got)),
        missed=tuple(sorted(missed)),
        wrongly_added=tuple(sorted(got - true_changes)),
        not_expressible=tuple(sorted(missed - expressible)),
    )

