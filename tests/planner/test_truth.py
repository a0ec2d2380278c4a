"""What a true human model implies: answers per question, and which of its changes were recovered."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.edits import Edit, apply_edits
from planner.study import Study, load_study, reference_human
from planner.truth import changes, edit_recovery, implied_answers

REPO = Path(__file__).resolve().parents[2]
# No option of any car question touches the light switches' cost.
OUTSIDE_THE_QUESTIONNAIRE = Edit(op="set_cost", action="leftlightoff", cost=3)


@pytest.fixture(scope="module")
def car() -> Study:
    return load_study(REPO / "studies" / "car")


def test_the_reference_model_implies_the_kept_answers_and_the_base_for_the_rest(car: Study) -> None:
    truth, kept = reference_human(car)
    answers = implied_answers(car.human, truth, car.questionnaire)
    assert kept == ("q1", "q2", "q4", "q5", "q6", "q8")
    assert {q: answers[q] for q in kept} == {"q1": "yes", "q2": "yes", "q4": "yes", "q5": "yes", "q6": "yes",
                                              "q8": "turn-taking"}
    # q3's "no" changes nothing, as the reference model does there; both q7 options change the
    # model and the reference model has neither change, so it does not decide q7.
    assert answers["q3"] == "no"
    assert answers["q7"] is None


def test_the_base_model_implies_every_no_change_answer(car: Study) -> None:
    answers = implied_answers(car.human, car.human, car.questionnaire)
    for question in car.questionnaire:
        empty = [o.value for o in question.options if not o.edits]
        assert answers[question.id] == (empty[0] if len(empty) == 1 else None)


def test_half_an_option_decides_nothing(car: Study) -> None:
    q2 = next(q for q in car.questionnaire if q.id == "q2")
    half = apply_edits(car.human, q2.option("yes").edits[:3])
    assert implied_answers(car.human, half, [q2]) == {"q2": None}


def test_recovery_names_missed_wrong_and_inexpressible_changes(car: Study) -> None:
    reference, _ = reference_human(car)
    truth = apply_edits(reference, [OUTSIDE_THE_QUESTIONNAIRE])
    outside = changes(reference, truth)
    assert len(outside) == 1

    exact = edit_recovery(car.human, reference, reference, car.questionnaire)
    assert exact.complete and not exact.missed and exact.recovered == tuple(sorted(changes(car.human, reference)))

    short = edit_recovery(car.human, truth, reference, car.questionnaire)
    assert short.missed == short.not_expressible == tuple(outside)
    assert not short.wrongly_added

    q3 = next(q for q in car.questionnaire if q.id == "q3")
    overdone = apply_edits(reference, q3.option("yes").edits)
    extra = edit_recovery(car.human, reference, overdone, car.questionnaire)
    assert set(extra.wrongly_added) == changes(reference, overdone)
    assert not extra.missed and not extra.not_expressible and not extra.complete
    # The inexpressible change leaves every answer as it was.
    assert implied_answers(car.human, truth, car.questionnaire) == implied_answers(car.human, reference,
                                                                                  car.questionnaire)
