"""planner/study.py: loading the shipped studies, and every kind of bad package a researcher can write."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from planner.errors import PDDLError, StudyError
from planner.grounding import ground
from planner.study import Study, human_model, load_study, reference_human
from planner.validate import validate

STUDIES = Path(__file__).resolve().parents[2] / "studies"

DOMAIN = """(define (domain lane)
  (:requirements :strips :typing :negative-preconditions :action-costs)
  (:types cell)
  (:predicates (at ?c - cell) (next ?a ?b - cell) (light) (waited))
  (:functions (total-cost))
  (:action lighton :parameters () :precondition (and (not (light))) :effect (and (light) (increase (total-cost) 1)))
  (:action move :parameters (?a ?b - cell) :precondition (and (at ?a) (next ?a ?b))
    :effect (and (at ?b) (not (at ?a)) (increase (total-cost) 1)))
  (:action wait1 :parameters (?c - cell) :precondition (and (at ?c)) :effect (and (waited) (increase (total-cost) 1))))
"""
PROBLEM = """(define (problem {name}) (:domain lane) (:objects c0 c1 c2 - cell)
  (:init (at c0) (next c0 c1) (next c1 c2) (= (total-cost) 0)) (:goal (and (at c2))))"""
QUESTIONNAIRE = """
[[questions]]
id = "signal"
text = "Should it signal before moving?"
kind = "yes_no"
reference_tally = { yes = 8, no = 2 }
  [[questions.options]]
  value = "yes"
  edits = [ { op = "add_precondition", action = "move", literal = "(light)" } ]
  [[questions.options]]
  value = "no"
  edits = []

[[questions]]
id = "waiting"
text = "How should it wait?"
kind = "choice"
  [[questions.options]]
  value = "one"
  label = "one general wait"
  edits = [
    { op = "remove_action", action = "wait1" },
    { op = "add_action", action = "wait", pddl = "(:action wait :parameters (?c - cell) :precondition (and (at ?c)) :effect (and (waited) (increase (total-cost) 1)))" },
  ]
  [[questions.options]]
  value = "counted"
  label = "counted waits"
  edits = [ { op = "set_cost", action = "wait1", cost = 2 } ]
"""


def make_study(root: Path, **files: str) -> Path:
    """A small valid study in `root`; `files` (relative path -> text, passed as **{...} since the
    paths contain '/') replace or add files."""
    defaults = {
        "study.toml": 'name = "Lane"\ninstructions = "Label each step."\n[settings]\nrenderer = "generic"\n',
        "robot.pddl": DOMAIN,
        "human.pddl": DOMAIN,
        "mapping.toml": '[actions]\nwait = ["wait1"]\n',
        "questionnaire.toml": QUESTIONNAIRE,
        "problems/train/lane-1.pddl": PROBLEM.format(name="lane-1"),
        "problems/test/lane-2.pddl": PROBLEM.format(name="lane-2"),
        "plans/lane-1.direct.plan": "(move c0 c1)\n(move c1 c2)\n; cost = 2 (general cost)\n",
    }
    defaults.update(files)
    for name, text in defaults.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return root


@pytest.fixture(scope="module")
def car() -> Study:
    return load_study(STUDIES / "car")


@pytest.fixture(scope="module")
def delivery() -> Study:
    return load_study(STUDIES / "delivery")


def test_car_package(car: Study) -> None:
    assert car.slug == "car" and car.settings.renderer == "car"
    splits = [p.split for p in car.problems]
    assert splits.count("train") == 16 and splits.count("test") == 13
    assert [q.id for q in car.questionnaire] == [f"q{i}" for i in range(1, 9)]
    assert [q.kind for q in car.questionnaire] == ["yes_no"] * 6 + ["choice"] * 2
    assert 36 <= len(car.plans) <= 48
    assert {p.problem for p in car.plans} == {p.name for p in car.problems if p.split == "train"}
    assert car.threshold == 0.7
    assert {"accelerate", "decelerate", "leftsqueeze1", "rightsqueeze3", "leftlighton", "rightlightoff",
            "slowdown", "waitatstopsign1", "waitatstopsign3", "atstopsignaccelerate", "atstopsignleft",
            "atstopsignright"} <= {a.name for a in car.robot.actions}


def test_delivery_package(delivery: Study) -> None:
    assert delivery.settings.renderer == "delivery"
    splits = [p.split for p in delivery.problems]
    assert splits.count("train") == 13 and splits.count("test") == 8
    assert {a.name for a in delivery.robot.actions} == {"pickup", "putdown", "stack", "unstack", "move"}
    assert delivery.questionnaire == () and not delivery.reference_tally
    assert len(delivery.plans) >= 20
    assert reference_human(delivery) == (delivery.human, ())


@pytest.mark.parametrize("slug", ["car", "delivery"])
def test_every_shipped_plan_is_a_valid_robot_plan(slug: str, car: Study, delivery: Study) -> None:
    study = car if slug == "car" else delivery
    for plan in study.plans:
        task = ground(study.robot, study.problem(plan.problem).problem)
        assert validate(task, plan.steps).valid, plan.id


def test_every_problem_declares_one_split_by_its_folder(car: Study) -> None:
    for p in car.problems:
        assert p.path.parent.name == p.split
        assert p.text == p.path.read_text(encoding="utf-8")


def test_for_human_drops_entries_the_human_model_lacks(car: Study) -> None:
    base = car.mapping.for_human(car.human)
    assert base.canonical_robot("waitatstopsign1 ego s2 l t0 t1") == "waitatstopsign1 ego s2 l t0 t1"
    assert base.canonical_robot("atstopsignleftonturn ego s2 a x1 b t1") == "atstopsignleft ego s2 a x1 b t1"
    edited = car.mapping.for_human(human_model(car, {"q8": "turn-taking"}))
    assert edited.canonical_robot("waitatstopsign2 ego s2 l t1 t2") == "waitatstopsign ego s2 l t1 t2"


def test_human_model_applies_answers_in_questionnaire_order(car: Study) -> None:
    assert human_model(car, {}) == car.human
    model = human_model(car, {"q7": "always", "q3": "yes"})
    accelerate = model.action("accelerate")
    assert accelerate is not None and "(not (besideemergency ?to ?l))" in [str(p) for p in accelerate.precondition]
    with pytest.raises(StudyError, match="has no option 'maybe'"):
        human_model(car, {"q1": "maybe"})
    with pytest.raises(StudyError, match="unknown question"):
        human_model(car, {"q42": "yes"})


def test_small_study_loads(tmp_path: Path) -> None:
    study = load_study(make_study(tmp_path / "lane"))
    assert study.slug == "lane" and study.name == "Lane" and study.description == ""
    assert [p.name for p in study.problems] == ["lane-1", "lane-2"]
    assert study.plans[0].id == "lane-1.direct" and study.plans[0].steps == ("move c0 c1", "move c1 c2")
    assert study.questionnaire[0].options[0].label == "Yes"
    assert study.settings.plans_per_participant == 8
    human, kept = reference_human(study)
    assert kept == ("signal",)
    move = human.action("move")
    assert move is not None and "(light)" in [str(p) for p in move.precondition]


@pytest.mark.parametrize(("files", "message"), [
    ({"study.toml": 'name = "x"\ncolour = "red"\n'}, "study.toml: unknown key(s) colour"),
    ({"study.toml": 'description = "x"\n'}, "'name' is required"),
    ({"study.toml": 'name = "x"\nthreshold = 1.2\n'}, "threshold must be in (0, 1]"),
    ({"study.toml": 'name = "x"\n[settings]\nrenderer = "3d"\n'}, "'renderer' must be one of"),
    ({"study.toml": 'name = "x"\n[settings]\nlease_minutes = 0\n'}, "'lease_minutes' must be a positive integer"),
    ({"study.toml": 'name = "x"\n[settings]\nredirect_url = "ftp://x"\n'}, "must start with http"),
    ({"study.toml": 'name = "x'}, "study.toml: "),
    ({"questionnaire.toml": QUESTIONNAIRE.replace('literal = "(light)"', 'literal = "(bright)"')},
     "questionnaire.toml: signal (yes): move: add precondition (bright): undefined predicate 'bright'"),
    ({"questionnaire.toml": QUESTIONNAIRE.replace('action = "move"', 'action = "fly"')},
     "questionnaire.toml: signal (yes): fly: add precondition (light): the model 'lane' has no action 'fly'"),
    ({"questionnaire.toml": QUESTIONNAIRE.replace('id = "waiting"', 'id = "signal"')}, "id 'signal' is used twice"),
    ({"questionnaire.toml": QUESTIONNAIRE.replace('kind = "choice"', 'kind = "scale"')}, "waiting: 'kind' must be"),
    ({"questionnaire.toml": QUESTIONNAIRE.replace('value = "no"', 'value = "nope"')},
     "signal: a yes_no question's options are \"yes\" then \"no\""),
    ({"questionnaire.toml": QUESTIONNAIRE.replace('op = "set_cost"', 'op = "tweak"')},
     "waiting (counted) edit 1: 'op' must be one of"),
    ({"questionnaire.toml": QUESTIONNAIRE.replace("yes = 8", "maybe = 8")}, "signal: 'reference_tally' must map"),
    ({"questionnaire.toml": QUESTIONNAIRE.replace('{ op = "set_cost", action = "wait1", cost = 2 }',
                                                  '{ op = "add_precondition", action = "move", literal = "(light)" }')},
     "waiting (counted) cannot be combined with signal (yes)"),
    ({"mapping.toml": '[actions]\nwait = ["wait7"]\n'}, "robot action 'wait7' (mapped from 'wait') is not in robot.pddl"),
    ({"mapping.toml": '[actions]\nhover = ["wait1"]\n'}, "human action 'hover' is neither in human.pddl nor added"),
    ({"mapping.toml": '[actions]\nwait = ["move"]\n'}, "'wait' takes 1 parameter(s) but robot action 'move' takes 2"),
    ({"human.pddl": DOMAIN.replace("(domain lane)", "(domain lane-human)")}, "must have the robot model's name"),
    ({"plans/lane-1.backwards.plan": "(move c1 c2)\n"}, "lane-1.backwards.plan: not a valid robot plan for 'lane-1': step 1"),
    ({"plans/lane-1.short.plan": "(move c0 c1)\n"}, "lane-1.short.plan: not a valid robot plan for 'lane-1': goal not reached"),
    ({"plans/lane-1.garbled.plan": "move c0 c1\n"}, "lane-1.garbled.plan:1: expected one action"),
    ({"plans/lane-9.direct.plan": "(move c0 c1)\n"}, "'lane-9' is not one"),
    ({"plans/notes.txt": "hello"}, "plans/ holds only"),
    ({"problems/lane-3.pddl": PROBLEM.format(name="lane-3")}, "problems go in problems/train/ or problems/test/"),
    ({"problems/test/lane-1.pddl": PROBLEM.format(name="lane-1")}, "'lane-1' already exists in another split"),
    ({"wording.toml": '[predicates]\nat = "{0} is at {1}"\n'},
     "wording.toml: [predicates] at: '{1}' but the predicate has 1 argument(s) ({0} to {0})"),
    ({"wording.toml": '[predicates]\nfly = "it flies"\n'},
     "wording.toml: [predicates] fly: no predicate 'fly' in robot.pddl or human.pddl"),
    ({"wording.toml": '[predicates]\nlight = "{name} is lit"\n'},
     "wording.toml: [predicates] light: '{name}' is not an argument field"),
    ({"wording.toml": '[predicates]\nat = "{0 is here"\n'}, "wording.toml: [predicates] at: "),
    ({"wording.toml": '[predicates]\nat = ""\n'}, "wording.toml: [predicates] at: the template must be a non-empty"),
    ({"wording.toml": '[words]\nat = "x"\n'}, "wording.toml: unknown key(s) words"),
    ({"wording.toml": '[predicates\n'}, "wording.toml: "),
])
def test_bad_packages_are_study_errors(tmp_path: Path, files: dict[str, str], message: str) -> None:
    root = make_study(tmp_path / "lane", **files)
    with pytest.raises(StudyError) as info:
        load_study(root)
    assert message in str(info.value)


def test_missing_required_file_names_it(tmp_path: Path) -> None:
    root = make_study(tmp_path / "lane")
    (root / "robot.pddl").unlink()
    with pytest.raises(StudyError, match=r"robot\.pddl: missing"):
        load_study(root)
    with pytest.raises(StudyError, match="not a study folder"):
        load_study(tmp_path / "nowhere")


def test_pddl_faults_keep_their_position(tmp_path: Path) -> None:
    root = make_study(tmp_path / "lane", **{"problems/train/lane-1.pddl": PROBLEM.format(name="lane-1")
                                            .replace("(at c0)", "(att c0)")})
    with pytest.raises(PDDLError) as info:
        load_study(root)
    assert info.value.file.endswith("lane-1.pddl") and info.value.line == 2
    assert "undefined predicate 'att'" in str(info.value)


def test_wording_is_read_in_file_order(tmp_path: Path) -> None:
    wording = '[predicates]\nnext = "{1} comes after {0}"\nat = "the car is at {0}"\nlight = "the light is on"\n'
    study = load_study(make_study(tmp_path / "lane", **{"wording.toml": wording}))
    assert list(study.wording.items()) == [("next", "{1} comes after {0}"), ("at", "the car is at {0}"),
                                           ("light", "the light is on")]
    assert study.wording_text == wording


def test_optional_files_may_be_absent(tmp_path: Path) -> None:
    root = make_study(tmp_path / "lane")
    for name in ("mapping.toml", "questionnaire.toml"):
        (root / name).unlink()
    shutil.rmtree(root / "plans")
    study = load_study(root)
    assert study.questionnaire == () and study.plans == () and study.mapping.robot_to_human == {}
    assert dict(study.wording) == {} and study.wording_text == ""
    assert reference_human(study) == (study.human, ())


def test_a_copied_car_study_with_a_broken_plan_names_the_plan(tmp_path: Path) -> None:
    root = tmp_path / "car"
    shutil.copytree(STUDIES / "car", root)
    plan = root / "plans" / "lane-change-left-1.late-signal.plan"
    plan.write_text(plan.read_text().replace("(leftsqueeze2 ego s1 l2 l1)\n", ""), encoding="utf-8")
    with pytest.raises(StudyError) as info:
        load_study(root)
    assert "lane-change-left-1.late-signal.plan: not a valid robot plan" in str(info.value)
    assert "leftsqueeze3 ego s1 l2 l1" in str(info.value)
