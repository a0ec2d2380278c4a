"""Aggregate questionnaire answers into the edits of the human model that people agree on.

Per question, the answers are tallied per option; the leading option wins only when its share of
the question's answers reaches the threshold (default 0.7, as the paper's domain modeller did:
16/4, 20/0, 18/2, 15/5, 17/3 and 15/5 pass, the "divided" 9/11 and 9/11 do not). A question with
no winner contributes no edits: the base model's assumption stands. Shares are compared exactly
(as fractions, the threshold read as the decimal it is written as), so 14 of 20 meets 0.7.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction

from planner.edits import Edit
from planner.errors import StudyError
from planner.questionnaire import Question, answer_edits

DEFAULT_THRESHOLD = 0.7


@dataclass(frozen=True)
class QuestionOutcome:
    """One question's tally and verdict. `counts` follows the question's option order."""

    question: str
    counts: tuple[tuple[str, int], ...]
    winner: str | None          # the option value kept, or None (divided, or no answers)
    share: Fraction             # the leading option's share of the answers (0 with no answers)

    @property
    def total(self) -> int:
        return sum(n for _, n in self.counts)

    @property
    def kept(self) -> bool:
        return self.winner is not None


@dataclass(frozen=True)
class Aggregation:
    """The verdict on every question of a questionnaire, in questionnaire order."""

    threshold: float
    outcomes: tuple[QuestionOutcome, ...]

    def winners(self) -> dict[str, str]:
        """question id -> winning option value, for the kept questions only."""
        return {o.question: o.winner for o in self.outcomes if o.winner is not None}

    def kept(self) -> tuple[str, ...]:
        return tuple(o.question for o in self.outcomes if o.kept)

    def dropped(self) -> tuple[str, ...]:
        return tuple(o.question for o in self.outcomes if not o.kept)


def check_threshold(threshold: float) -> Fraction:
    """The threshold as an exact fraction; it must lie in (0, 1]."""
    if isinstance(threshold, bool) or not isinstance(threshold, int | float):
        raise StudyError(f"the answer threshold must be a number, got {threshold!r}")
    exact = Fraction(str(threshold))
    if not 0 < exact <= 1:
        raise StudyError(f"the answer threshold must be in (0, 1], got {threshold}")
    return exact


def tally(questions: Sequence[Question], responses: Iterable[Mapping[str, str]]) -> dict[str, Counter[str]]:
    """Count each participant's answers (a mapping question id -> option value) per question.

    A participant may skip questions; an unknown question or option is an error, because it means
    the answers were collected with another questionnaire than the one being aggregated.
    """
    options = {q.id: {o.value for o in q.options} for q in questions}
    counts: dict[str, Counter[str]] = {q.id: Counter() for q in questions}
    for n, response in enumerate(responses, start=1):
        for qid, value in response.items():
            if qid not in options:
                raise StudyError(f"response {n}: unknown question '{qid}'")
            if value not in options[qid]:
                raise StudyError(f"response {n}: '{value}' is not an option of question '{qid}' "
                                 f"(options: {', '.join(sorted(options[qid]))})")
            counts[qid][value] += 1
    return counts


def aggregate(questions: Sequence[Question], tallies: Mapping[str, Mapping[str, int]],
              threshold: float = DEFAULT_THRESHOLD) -> Aggregation:
    """Decide every question from its tally; questions absent from `tallies` have no answers."""
    exact = check_threshold(threshold)
    known = {q.id for q in questions}
    for qid in tallies:
        if qid not in known:
            raise StudyError(f"tally for unknown question '{qid}'")
    return Aggregation(threshold, tuple(_decide(q, tallies.get(q.id, {}), exact) for q in questions))


def _decide(question: Question, counts: Mapping[str, int], threshold: Fraction) -> QuestionOutcome:
    values = [o.value for o in question.options]
    for value, n in counts.items():
        if value not in values:
            raise StudyError(f"question '{question.id}': tally for unknown option '{value}'")
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise StudyError(f"question '{question.id}': the count of '{value}' must be a "
                             f"non-negative integer, got {n!r}")
    ordered = tuple((v, int(counts.get(v, 0))) for v in values)
    total = sum(n for _, n in ordered)
    if total == 0:
        return QuestionOutcome(question.id, ordered, None, Fraction(0))
    top = max(n for _, n in ordered)
    leaders = [v for v, n in ordered if n == top]
    share = Fraction(top, total)
    winner = leaders[0] if len(leaders) == 1 and share >= threshold else None
    return QuestionOutcome(question.id, ordered, winner, share)


def winning_edits(questions: Sequence[Question], aggregation: Aggregation) -> tuple[Edit, ...]:
    """The edits of the kept answers, in questionnaire order then option edit order."""
    return answer_edits(questions, aggregation.winners())
