"""`explicable simulate-labels`, `features` and `train` (app/cli/learning.py) on a tiny study."""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from app.cli import cli
from planner.features import FEATURES_COLUMNS, LABELS_COLUMNS
from planner.learning import ALGORITHMS, FEATURES_VERSION, human_model_hash, load_model

STUDY = Path(__file__).resolve().parents[1] / "fixtures" / "lane-study"


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """simulate-labels -> features -> train once, for all the tests below (train takes seconds)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("EXPLICABLE_MODEL_KEY", "cli-test-key")
    tmp = tmp_path_factory.mktemp("pipeline")
    out: dict[str, object] = {"tmp": tmp}
    out["simulate"] = invoke("simulate-labels", str(STUDY), "-o", str(tmp / "LABELS.csv"), "--participants", "4",
                             "--seed", "3", "--noise", "0.05", "--json")
    out["features"] = invoke("features", str(STUDY), str(tmp / "LABELS.csv"), "-o", str(tmp / "FEATURES.csv"),
                             "--json")
    out["train"] = invoke("train", str(tmp / "FEATURES.csv"), "-o", str(tmp / "MODEL"), "--json", "--seed", "0")
    yield out
    mp.undo()


def test_simulate_labels_writes_labels_csv(pipeline):
    code, out, err = pipeline["simulate"]
    assert code == 0, err
    data = json.loads(out)
    # The fixture's 11 training plans (3+3+3+2) of 3, 3, 4 and 2 steps: 9+9+12+4 = 34 steps, x4.
    assert (data["rows"], data["plans"], data["participants"]) == (136, 11, 4)
    rows = list(csv.reader(io.StringIO((pipeline["tmp"] / "LABELS.csv").read_text())))
    assert tuple(rows[0]) == LABELS_COLUMNS and len(rows) == 137
    again = invoke("simulate-labels", str(STUDY), "-o", str(pipeline["tmp"] / "again.csv"), "--participants", "4",
                   "--seed", "3", "--noise", "0.05")
    assert again[0] == 0
    assert (pipeline["tmp"] / "again.csv").read_text() == (pipeline["tmp"] / "LABELS.csv").read_text()


def test_features_writes_one_row_per_plan_and_participant(pipeline):
    code, out, err = pipeline["features"]
    assert code == 0, err
    data = json.loads(out)
    assert data["rows"] == 44 and data["problems"] == 4 and data["features_version"] == FEATURES_VERSION
    assert data["human_model_hash"] == human_model_hash((STUDY / "human.pddl").read_text())
    late = next(p for p in data["plans"] if p["plan_id"] == "lane-1.late")
    # As hand-computed in test_distances (the same lane models): dA 0, dC 1 - 6/8, dS 2/3.
    assert (late["action"], late["causal_link"], late["state_sequence"]) == pytest.approx((0, 0.25, 2 / 3))
    rows = list(csv.DictReader(io.StringIO((pipeline["tmp"] / "FEATURES.csv").read_text())))
    assert list(rows[0]) == list(FEATURES_COLUMNS)


def test_train_prints_the_r2_table_and_writes_a_loadable_model(pipeline, monkeypatch):
    code, out, err = pipeline["train"]
    assert code == 0, err
    data = json.loads(out)
    assert set(data["scores"]) == set(ALGORITHMS)
    for s in data["scores"].values():
        assert isinstance(s["fit_r2"], float) and isinstance(s["heldout_r2"], float)
    assert data["chosen"] == max(data["scores"], key=lambda a: data["scores"][a]["heldout_r2"])
    assert data["folds"] == 4 and data["samples"] == 44 and data["problems"] == 4
    monkeypatch.setenv("EXPLICABLE_MODEL_KEY", "cli-test-key")
    model = load_model(pipeline["tmp"] / "MODEL")
    assert model.metadata.algorithm == data["chosen"]
    assert model.metadata.human_model_hash == data["human_model_hash"] == human_model_hash(
        (STUDY / "human.pddl").read_text())
    # The simulated participants punish moving in the dark: light-first plans score higher.
    early, late = model.predict([[0, 0.25, 0], [0, 0.25, 2 / 3]])
    assert early > late


def test_train_text_output_and_no_m_h_warning(tmp_path, monkeypatch):
    monkeypatch.setenv("EXPLICABLE_MODEL_KEY", "cli-test-key")
    lines = ["problem,action,causal_link,state_sequence,score"]
    for g in range(3):
        for i in range(6):
            x = i / 5
            lines.append(f"p{g},{x},{x / 2},{1 - x},{1 - x / 2}")
    (tmp_path / "F.csv").write_text("\n".join(lines) + "\n")
    code, out, err = invoke("train", str(tmp_path / "F.csv"), "-o", str(tmp_path / "M"), "--folds", "3")
    assert code == 0, err
    assert out.splitlines()[0].split()[:3] == ["algorithm", "fit", "R^2"]
    assert "kept " in out.splitlines()[-1] and "3 folds by problem" in out
    assert "names no M_H" in err
    assert load_model(tmp_path / "M").metadata.human_model_hash is None
    # An existing model is not replaced without --force.
    code, _, err = invoke("train", str(tmp_path / "F.csv"), "-o", str(tmp_path / "M"))
    assert code == 2 and "--force" in err


@pytest.mark.parametrize("text, message", [
    ("problem,action,causal_link,state_sequence,score\np,0,0,0,1\np,1,1,1,0\n", "at least 2 problems"),
    ("problem,action,causal_link,state_sequence\n", r"F.csv:1: missing column\(s\) score"),
    ("problem,action,causal_link,state_sequence,score,features_version\np,0,0,0,1,999\nq,0,0,0,1,999\n",
     "features_version 999"),
])
def test_train_bad_input_is_one_line_status_2(tmp_path, text, message):
    (tmp_path / "F.csv").write_text(text)
    code, out, err = invoke("train", str(tmp_path / "F.csv"), "-o", str(tmp_path / "M"))
    assert code == 2 and out == "" and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1 and re.search(message, err), err


def test_features_bad_labels_is_one_line_status_2(tmp_path):
    (tmp_path / "L.csv").write_text("problem,plan_id,participant,step,action,label\n"
                                    "lane-1,lane-1.late,a,1,lighton,1\n")
    code, out, err = invoke("features", str(STUDY), str(tmp_path / "L.csv"), "-o", str(tmp_path / "F.csv"))
    assert code == 2 and out == ""
    assert err.strip() == (f"{tmp_path / 'L.csv'}:2: step 1 of plan 'lane-1.late' is 'move c0 c1', "
                           "not 'lighton'")
    assert not (tmp_path / "F.csv").exists()


def test_features_against_another_m_h(tmp_path, pipeline):
    # M_H = M_R (with wait): light-last plans become expected, and the hash names this file.
    other = tmp_path / "same.pddl"
    other.write_text((STUDY / "robot.pddl").read_text().replace("wait1", "wait"))
    code, out, err = invoke("features", str(STUDY), str(pipeline["tmp"] / "LABELS.csv"), "-o",
                            str(tmp_path / "F.csv"), "--human", str(other), "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["human_model_hash"] == human_model_hash(other.read_text())
    late = next(p for p in data["plans"] if p["plan_id"] == "lane-1.late")
    assert (late["action"], late["causal_link"], late["state_sequence"]) == (0, 0, 0)


def test_simulate_labels_options_are_checked(tmp_path):
    code, _, err = invoke("simulate-labels", str(STUDY), "-o", str(tmp_path / "L.csv"), "--split", "dev")
    assert code == 2 and "--split" in err
    code, _, err = invoke("simulate-labels", str(STUDY), "-o", str(tmp_path / "L.csv"), "--criterion", "x")
    assert code == 2 and "--criterion" in err
    code, out, _ = invoke("simulate-labels", str(STUDY), "-o", str(tmp_path / "L.csv"), "--criterion", "optimal",
                          "--json")
    assert code == 0 and json.loads(out)["criterion"] == "optimal"
    code, out, _ = invoke("simulate-labels", str(STUDY), "-o", str(tmp_path / "L.csv"), "--split", "test", "--json")
    assert code == 0 and json.loads(out)["plans"] == 2
    code, _, err = invoke("simulate-labels", str(tmp_path / "nowhere"), "-o", str(tmp_path / "L.csv"))
    assert code == 2 and "nowhere" in err


def test_reference_answers_and_save_human_on_the_car_study(tmp_path):
    car = STUDY.parents[2] / "studies" / "car"
    if not (car / "plans").is_dir():
        pytest.skip("studies/car ships no plans yet")
    labels, saved = tmp_path / "L.csv", tmp_path / "human-reference.pddl"
    assert invoke("simulate-labels", str(car), "-o", str(labels), "--reference-answers")[0] == 0
    code, out, err = invoke("features", str(car), str(labels), "-o", str(tmp_path / "F.csv"), "--reference-answers",
                            "--save-human", str(saved), "--json")
    assert code == 0, err
    data = json.loads(out)
    # The saved M_H is the one the rows name: `search --human` on it passes the model's check.
    assert data["human_model_hash"] == human_model_hash(saved.read_text())
    assert data["human_model_hash"] != human_model_hash((car / "human.pddl").read_text())
    code, _, err = invoke("features", str(car), str(labels), "-o", str(tmp_path / "G.csv"), "--reference-answers",
                          "--human", str(saved))
    assert code == 2 and "exclusive" in err


def test_features_report_a_cut_expected_plan_set(tmp_path, pipeline):
    # lane-2 has three optimal M_H plans; --limit 1 keeps the first and says so.
    code, out, err = invoke("features", str(STUDY), str(pipeline["tmp"] / "LABELS.csv"), "-o",
                            str(tmp_path / "F.csv"), "--limit", "1", "--json")
    assert code == 0
    assert "cut at --limit 1" in err and "lane-2" in err
    data = json.loads(out)
    assert data["incomplete_problems"] == ["lane-2"]
    rows = list(csv.DictReader(io.StringIO((tmp_path / "F.csv").read_text())))
    assert {r["expected_complete"] for r in rows if r["problem"] == "lane-2"} == {"false"}
    assert {r["expected_complete"] for r in rows if r["problem"] != "lane-2"} == {"true"}


def test_train_refuses_a_file_as_model_folder_before_training(tmp_path):
    (tmp_path / "F.csv").write_text("problem,action,causal_link,state_sequence,score\np,0,0,0,1\nq,1,1,1,0\n")
    (tmp_path / "M").write_text("not a folder")
    code, out, err = invoke("train", str(tmp_path / "F.csv"), "-o", str(tmp_path / "M"), "--force")
    assert code == 2 and out == "" and "is not a folder" in err and "Traceback" not in err
    assert (tmp_path / "M").read_text() == "not a folder"


def test_unsolvable_m_h_is_status_1(tmp_path, pipeline):
    stuck = tmp_path / "stuck.pddl"
    stuck.write_text((STUDY / "human.pddl").read_text().replace("(and (not (light)))", "(and (light))"))
    code, _, err = invoke("features", str(STUDY), str(pipeline["tmp"] / "LABELS.csv"), "-o", str(tmp_path / "F.csv"),
                          "--human", str(stuck))
    assert code == 1 and "no plan" in err
    code, _, err = invoke("simulate-labels", str(STUDY), "-o", str(tmp_path / "L.csv"), "--human", str(stuck))
    assert code == 1 and "no plan" in err
