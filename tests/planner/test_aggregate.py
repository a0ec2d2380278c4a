"""planner/aggregate.py: Table 1 of the paper, the threshold's edge cases, tallying responses."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import pytest

from planner.aggregate import aggregate, tally, winning_edits
from planner.edits import apply_edits
from planner.errors import StudyError
from planner.pddl.model import Atom, Literal
from planner.questionnaire import AnswerOption, Question
from planner.study import Study, load_study

CAR = Path(__file__).resolve().parents[2] / "studies" / "car"

# Table 1: (yes, no); for the two choice questions, per the paper's text, q8's 15 are for choice 2.
TABLE_1 = {
    "q1": {"yes": 16, "no": 4}, "q2": {"yes": 20, "no": 0}, "q3": {"yes": 9, "no": 11},
    "q4": {"yes": 18, "no": 2}, "q5": {"yes": 15, "no": 5}, "q6": {"yes": 17, "no": 3},
    "q7": {"always": 9, "when-possible": 11}, "q8": {"extra-safe": 5, "turn-taking": 15},
}


@pytest.fixture(scope="module")
def car() -> Study:
    return load_study(CAR)


def test_table_1_keeps_questions_1_2_4_5_6_8(car: Study) -> None:
    result = aggregate(car.questionnaire, TABLE_1, 0.7)
    assert result.kept() == ("q1", "q2", "q4", "q5", "q6", "q8")
    assert result.dropped() == ("q3", "q7")
    assert result.winners() == {"q1": "yes", "q2": "yes", "q4": "yes", "q5": "yes", "q6": "yes",
                                "q8": "turn-taking"}
    shares = {o.question: o.share for o in result.outcomes}
    assert shares["q3"] == Fraction(11, 20) and shares["q7"] == Fraction(11, 20)
    assert shares["q5"] == Fraction(3, 4)


def test_the_packaged_reference_tally_is_table_1(car: Study) -> None:
    assert {q: dict(t) for q, t in car.reference_tally.items()} == TABLE_1


def test_table_1_human_model_has_the_papers_two_edits(car: Study) -> None:
    """Question 1: four (not (squeezing... ?x)) preconditions on Accelerate and SlowDown.
    Question 8: waitatstopsign1..3 replaced by one waitatstopsign that does not touch waiting1..3,
    and no waiting3 precondition on atStopSignAccelerate/Left/Right."""
    human = apply_edits(car.human, winning_edits(car.questionnaire, aggregate(car.questionnaire, TABLE_1)))
    squeezing = [Literal(Atom(p, ("?x",)), positive=False)
                 for p in ("squeezingleft", "squeezingleft2", "squeezingright", "squeezingright2")]
    for name in ("accelerate", "slowdown"):
        action = human.action(name)
        assert action is not None
        assert all(lit in action.precondition for lit in squeezing), name
    names = {a.name for a in human.actions}
    assert "waitatstopsign" in names
    assert not names & {"waitatstopsign1", "waitatstopsign2", "waitatstopsign3"}
    wait = human.action("waitatstopsign")
    assert wait is not None
    touched = {lit.atom.predicate for lit in wait.precondition} | {a.predicate for a in wait.add_effects} \
        | {a.predicate for a in wait.del_effects}
    assert not touched & {"waiting1", "waiting2", "waiting3"}
    for name in ("atstopsignaccelerate", "atstopsignleft", "atstopsignright"):
        action = human.action(name)
        assert action is not None
        assert Literal(Atom("waiting3", ("?x",))) not in action.precondition
        base = car.human.action(name)
        assert base is not None and Literal(Atom("waiting3", ("?x",))) in base.precondition
    # The dropped questions left no trace: q3's automatic signal is not an effect of any squeeze.
    squeeze = human.action("leftsqueeze1")
    assert squeeze is not None and Atom("leftlighton", ("?x",)) not in squeeze.add_effects


def _question(qid: str = "q") -> Question:
    return Question(qid, "?", "yes_no", (AnswerOption("yes", "Yes", ()), AnswerOption("no", "No", ())))


@pytest.mark.parametrize(("yes", "no", "threshold", "winner"), [
    (7, 3, 0.7, "yes"),       # exactly at the threshold counts (0.7 * 10 is not 7.000...01)
    (14, 6, 0.7, "yes"),
    (69, 31, 0.7, None),
    (3, 7, 0.7, "no"),
    (5, 5, 0.5, None),        # a tie never has a winner, even at a threshold of one half
    (6, 4, 0.5, "yes"),
    (0, 0, 0.7, None),        # no answers: the base model stands
    (1, 0, 1.0, "yes"),
])
def test_threshold_edges(yes: int, no: int, threshold: float, winner: str | None) -> None:
    outcome = aggregate([_question()], {"q": {"yes": yes, "no": no}}, threshold).outcomes[0]
    assert outcome.winner == winner
    assert outcome.total == yes + no


def test_questions_without_tally_have_no_winner() -> None:
    result = aggregate([_question("a"), _question("b")], {"a": {"yes": 3}})
    assert result.winners() == {"a": "yes"}
    assert result.dropped() == ("b",)


@pytest.mark.parametrize(("tallies", "threshold", "message"), [
    ({"q": {"yes": 1}}, 0.0, "in \\(0, 1\\]"),
    ({"q": {"yes": 1}}, 1.5, "in \\(0, 1\\]"),
    ({"q": {"maybe": 1}}, 0.7, "unknown option 'maybe'"),
    ({"q": {"yes": -1}}, 0.7, "non-negative integer"),
    ({"other": {"yes": 1}}, 0.7, "unknown question 'other'"),
])
def test_bad_tallies_are_errors(tallies: dict[str, dict[str, int]], threshold: float, message: str) -> None:
    with pytest.raises(StudyError, match=message):
        aggregate([_question()], tallies, threshold)


def test_tally_counts_responses_and_rejects_foreign_answers(car: Study) -> None:
    responses = [{"q1": "yes", "q8": "turn-taking"}, {"q1": "no"}, {"q1": "yes", "q8": "extra-safe"}]
    counts = tally(car.questionnaire, responses)
    assert counts["q1"] == {"yes": 2, "no": 1}
    assert counts["q8"] == {"turn-taking": 1, "extra-safe": 1}
    assert counts["q3"] == {}
    with pytest.raises(StudyError, match="response 2: 'maybe' is not an option of question 'q1'"):
        tally(car.questionnaire, [{"q1": "yes"}, {"q1": "maybe"}])
    with pytest.raises(StudyError, match="unknown question 'q9'"):
        tally(car.questionnaire, [{"q9": "yes"}])
