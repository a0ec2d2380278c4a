"""The whole loop on the car study, as a lab runs it: simulated participants label and answer
through HTTP on a real server (`explicable serve`, its job worker beside it), the researcher's
steps are the `explicable study ...` commands, and the results equal an independent
recomputation from the exported labels.

The crowd's answers are aggregated and approved as human-model version 1 (`study aggregate
--approve`), and retraining and generation use that version.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from scipy import stats

from app.pilot.crowd import run_crowd
from app.pilot.server import cli, local_server
from planner.grounding import ground
from planner.simulated_participants import TrueModel, population
from planner.study import load_study, reference_human
from planner.study_check import check_problem
from planner.validate import validate

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _json(env: dict[str, str], *args: str) -> dict:  # type: ignore[type-arg]
    return json.loads(cli(env, *args, "--json"))


@pytest.mark.slow
def test_the_car_study_loop_through_http_and_the_command_line(tmp_path: Path) -> None:
    study = load_study(STUDIES / "car")
    truth, _ = reference_human(study)
    model = TrueModel.of("reference", truth, robot=study.robot, base=study.human, mapping=study.mapping,
                         questions=study.questionnaire)
    problems = [p.problem for p in study.problems]
    with local_server(tmp_path / "server", studies=[STUDIES / "car"]) as server:
        env = server.env
        trained = run_crowd(server.url, slug="car", people=population([(model, 1.0)], 20, noise=0.1, seed=0),
                            problems=problems, pid_prefix="train")
        assert all(o.stage == "completed" for o in trained)

        cli(env, "study", "aggregate", "car", "--approve")
        retrained = _json(env, "study", "retrain", "car", "--algorithm", "decision_tree")
        result = retrained["result"]
        assert result["human_version"] == 1
        assert retrained["status"] == "succeeded" and result["model_version"] == 1
        # One sample per participant and plan, but for a problem the approved M_H cannot solve
        # (the crowd can keep the undecided q7 "always", which strands move-over-2): left out.
        problem_of = {p.id: p.problem for p in study.plans}
        skipped = set(result["skipped_problems"])
        assert skipped <= {"move-over-2"}, skipped
        assert result["samples"] == sum(problem_of[key] not in skipped for o in trained for key in o.labels)
        assert {s["algorithm"] for s in result["scores"]} == {"decision_tree"}
        cli(env, "study", "approve-model", "car", "1")

        generated = _json(env, "study", "generate", "car", "--time-limit", "20")["result"]["problems"]
        tests = {p.name: p for p in study.problems if p.split == "test"}
        assert set(generated) == set(tests)
        # `study check`'s rows, for the test problems only (the command is tested in tests/cli).
        mapping = study.mapping.for_human(truth)
        check = {name: check_problem(study, problem, truth, mapping) for name, problem in tests.items()}
        for name, entry in generated.items():
            assert validate(ground(study.robot, tests[name].problem), entry["pick"]["plan"]).valid, name
            assert entry["pick"]["score"] >= entry["optimal"]["score"], name
            explicable, optimal = check[name].explicable_cost, check[name].robot_cost
            assert explicable is not None and optimal is not None, check[name]
            if explicable > optimal:  # the optimal plan is not expected
                assert not entry["pick_is_optimal"], name

        published = _json(env, "study", "publish", "car")
        assert published["phase"] == "test" and len(published["plans"]) == 13
        tested = run_crowd(server.url, slug="car", people=population([(model, 1.0)], 10, noise=0.1, seed=1),
                           problems=problems, pid_prefix="test")
        assert all(o.stage == "completed" and not o.answers for o in tested)  # no questionnaire
        with pytest.raises(RuntimeError, match="already has"):
            cli(env, "study", "publish", "car")

        results = _json(env, "study", "results", "car", "-o", str(tmp_path / "results"))
        cli(env, "study", "export", "car", "-o", str(tmp_path / "export"))

    assert {p.name for p in (tmp_path / "results").iterdir()} >= {"results.json", "test_scores.svg",
                                                                "test_costs.svg", "search_curve.svg"}
    scores: dict[str, dict[str, list[int]]] = {}
    with (tmp_path / "export" / "labels.csv").open(encoding="utf-8") as f:
        for row in csv.DictReader(f):
            if row["phase"] == "test":
                scores.setdefault(row["plan_id"], {}).setdefault(row["participant"], []).append(int(row["label"]))
    x, y = [], []
    for row in results["problems"]:
        for role in ("explicable", "optimal"):
            per_person = [sum(v) / len(v) for v in scores.get(row[role]["plan_id"], {}).values()]
            assert row[role]["n"] == len(per_person)
            if per_person:
                mean = sum(per_person) / len(per_person)
                assert row[role]["score"] == pytest.approx(mean)
                sem = stats.sem(per_person) if len(per_person) > 1 else 0.0
                if sem > 0:
                    lo, hi = stats.t.interval(0.95, len(per_person) - 1, loc=mean, scale=sem)
                    assert row[role]["ci95"] == pytest.approx([max(0.0, lo), min(1.0, hi)])
        x.append(row["explicable"]["score"])
        y.append(row["optimal"]["score"])
    direct = stats.wilcoxon(x, y, zero_method="wilcox")
    assert results["wilcoxon"]["statistic"] == pytest.approx(direct.statistic)
    assert results["wilcoxon"]["p_value"] == pytest.approx(direct.pvalue)
