"""planner/study.py, per phase: [settings.train]/[settings.test] over [settings], [train]/[test]
texts over the study-wide consent and instructions, and the shipped studies' test-phase texts."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest
from test_study import STUDIES, make_study

from planner.errors import StudyError
from planner.study import PhaseSettings, StudySettings, load_study, phase_settings

HEAD = 'name = "Lane"\nconsent = "Label plans, then answer two questions."\ninstructions = "Label each step."\n'


def test_a_phase_table_overrides_only_the_keys_it_gives(tmp_path: Path) -> None:
    toml = HEAD + ("[test]\nconsent = \"Label plans.\"\n"
                   "[settings]\nparticipants_per_plan = 4\nlease_minutes = 20\n"
                   "[settings.test]\nparticipants_per_plan = 10\nplans_per_participant = 5\n")
    study = load_study(make_study(tmp_path / "lane", **{"study.toml": toml}))
    assert study.settings.phase("train") == PhaseSettings(plans_per_participant=8, participants_per_plan=4,
                                                          lease_minutes=20)
    assert study.settings.phase("test") == PhaseSettings(plans_per_participant=5, participants_per_plan=10,
                                                         lease_minutes=20)
    assert study.settings.phases == {"test": {"participants_per_plan": 10, "plans_per_participant": 5}}
    assert study.text_for("consent", "test") == "Label plans."
    assert study.text_for("consent", "train") == "Label plans, then answer two questions."
    assert study.text_for("instructions", "test") == "Label each step."


def test_stored_settings_read_back_per_phase() -> None:
    """What the web platform stores (asdict) reads back the same; a mapping stored before
    per-phase settings existed reads as the study-wide values."""
    settings = StudySettings(participants_per_plan=3, phases={"test": {"lease_minutes": 5}})
    stored = dataclasses.asdict(settings)
    assert phase_settings(stored, "test") == settings.phase("test") == PhaseSettings(8, 3, 5)
    old = {"plans_per_participant": 6, "participants_per_plan": 2, "lease_minutes": 30, "renderer": "car"}
    assert phase_settings(old, "test") == phase_settings(old, "train") == PhaseSettings(6, 2, 30)
    with pytest.raises(StudyError, match="unknown phase 'pilot'"):
        phase_settings(stored, "pilot")


@pytest.mark.parametrize(("toml", "message"), [
    ('[settings.test]\nparticipants_per_plan = 0\n',
     "study.toml [settings.test]: 'participants_per_plan' must be a positive integer, got 0"),
    ('[settings.train]\nplans_per_participant = "8"\n',
     "study.toml [settings.train]: 'plans_per_participant' must be a positive integer, got '8'"),
    ('[settings.test]\nrenderer = "car"\n', "study.toml [settings.test]: unknown key(s) renderer"),
    ('[settings]\ntest = 3\n', "study.toml [settings.test]: must be a table"),
    ('[settings.pilot]\nlease_minutes = 3\n', "study.toml [settings]: unknown key(s) pilot"),
    ('[test]\nthreshold = 0.5\n', "study.toml [test]: unknown key(s) threshold"),
    ('[test]\nconsent = ""\n', "study.toml [test]: 'consent' must be a non-empty string"),
    ('test = "x"\n', "study.toml [test]: must be a table"),
])
def test_bad_phase_tables_name_file_and_key(tmp_path: Path, toml: str, message: str) -> None:
    root = make_study(tmp_path / "lane", **{"study.toml": HEAD + toml})
    with pytest.raises(StudyError) as info:
        load_study(root)
    assert message in str(info.value)
    assert str(root / "study.toml") in str(info.value)


QUESTIONNAIRE_WORDS = re.compile(r"question|questionnaire|survey", re.IGNORECASE)


@pytest.mark.parametrize("slug", ["car", "delivery"])
def test_shipped_test_phase_texts_promise_no_questionnaire(slug: str) -> None:
    """The test phase has no questionnaire; its consent and instructions must not promise one."""
    study = load_study(STUDIES / slug)
    for key in ("consent", "instructions"):
        assert not QUESTIONNAIRE_WORDS.search(study.text_for(key, "test")), (slug, key)
    if study.questionnaire:
        assert QUESTIONNAIRE_WORDS.search(study.text_for("consent", "train"))


def test_shipped_test_phases_have_the_papers_participants_per_plan() -> None:
    """Section 4: 10 test subjects scored the car test plans, 9 the delivery ones."""
    car, delivery = load_study(STUDIES / "car"), load_study(STUDIES / "delivery")
    assert (car.settings.phase("train").participants_per_plan,
            car.settings.phase("test").participants_per_plan) == (4, 10)
    assert (delivery.settings.phase("train").participants_per_plan,
            delivery.settings.phase("test").participants_per_plan) == (2, 9)
