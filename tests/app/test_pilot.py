"""The pilot: the car study's whole loop with simulated participants through a real server.

- 20 training and 10 test participants at noise 0.1 recover every question M_H* decides, the
  explicable plans score higher than the optimal ones where they differ, and the report's numbers
  equal a recomputation from the study's own export;
- an M_H* that differs in something no answer can express shows it as not recoverable (piloted
  with `--url` on a server that is already running).

Every admin step (import, approve M_H, retrain, approve the model, generate, publish, export)
goes through the console's pages, as in a browser.
"""

from __future__ import annotations

import csv
import io
import json
import os
import statistics
import zipfile
from pathlib import Path

import pytest

from app.pilot.run import PilotConfig, run_pilot
from app.pilot.server import cli, local_server
from planner.edits import Edit, apply_edits
from planner.pddl.printer import print_domain
from planner.study import load_study, reference_human

CAR = Path(__file__).resolve().parents[2] / "studies" / "car"
pytestmark = pytest.mark.slow


def export_of(out: Path) -> dict[str, bytes]:
    """The study's export, made afresh from the pilot's database by the command line."""
    env = {**os.environ, "DATABASE_URL": f"sqlite:///{out / 'server' / 'explicable.db'}"}
    cli(env, "study", "export", "car", "-o", str(out / "export.zip"))
    with zipfile.ZipFile(out / "export.zip") as archive:
        return {name.split("/", 1)[1]: archive.read(name) for name in archive.namelist()}


def test_a_pilot_of_the_car_study_recovers_the_model_and_its_numbers_come_from_the_export(tmp_path: Path) -> None:
    # Seed 3's answers (the same every run: they do not depend on the plans the server deals)
    # leave q7, which M_H* does not decide, at 10 against 10, below the study's 0.7 threshold.
    report = run_pilot(PilotConfig(study=CAR, participants=20, test_participants=10, noise=0.1, seed=3,
                                   out=tmp_path, concurrency=1, dwell=(0.0, 0.0)), search_seconds=20)
    assert (tmp_path / "report.html").stat().st_size > 5_000
    decided = [q for q in report["questions"] if q["true_answer"] is not None]
    assert len(decided) == 7 and all(q["recovered"] for q in decided), report["questions"]
    assert not report["edits"]["missed"] and not report["edits"]["wrongly_added"]
    assert report["heldout_r2"] is not None
    # With about three test labels per plan, a single problem's gap has a standard error near
    # 0.25 and can tie or even reverse by chance (and the time-limited search finds fewer
    # candidates on a loaded machine); across the problems where the plans differ, the explicable
    # plans must win clearly.
    differing = [p for p in report["problems"] if not p["same_plan"]]
    gaps = [p["explicable"]["score"] - p["optimal"]["score"] for p in differing]
    assert differing and statistics.fmean(gaps) > 0.1, gaps
    assert sum(g > 0 for g in gaps) >= 0.75 * len(gaps), gaps
    assert report["wilcoxon"]["p_value"] is not None and report["wilcoxon"]["p_value"] < 0.05
    assert set(report["seconds"]) >= {"setup", "train", "human_model", "retrain", "generate", "publish", "test",
                                      "total"}

    files = export_of(tmp_path)
    scores = [r for r in csv.DictReader(io.StringIO(files["scores.csv"].decode())) if r["phase"] == "test"]
    by_plan: dict[str, list[float]] = {}
    for row in scores:
        by_plan.setdefault(row["plan_id"], []).append(float(row["score"]))
    for p in report["problems"]:
        for role in ("explicable", "optimal"):
            mine = by_plan.get(p[role]["plan_id"], [])
            assert p[role]["n"] == len(mine)
            assert p[role]["score"] == pytest.approx(statistics.fmean(mine))
    versions = list(csv.DictReader(io.StringIO(files["human_models.csv"].decode())))
    assert {q["id"]: q["kept_answer"] for q in report["questions"] if q["kept_answer"]} == \
        json.loads(versions[-1]["winners"])


def test_a_change_no_answer_can_express_is_reported_as_not_recoverable_piloting_a_running_server(
        tmp_path: Path) -> None:
    """`explicable pilot --url --admin` on a server that is already running (without the study,
    which the pilot imports through the console). One algorithm, not the best of four: what is
    checked here is M_H's edits, and the first test pilots the default retraining."""
    car = load_study(CAR)
    truth = apply_edits(reference_human(car)[0], [Edit(op="set_cost", action="leftlightoff", cost=3)])
    path = tmp_path / "true-human.pddl"
    path.write_text(print_domain(truth), encoding="utf-8")
    password = "running server admin password"
    with local_server(tmp_path / "server") as server:
        cli(server.env, "user", "create", "lab-admin@example.org", "--role", "admin", "--password-stdin",
            stdin=password + "\n")
        env = {**os.environ, "EXPLICABLE_ADMIN_PASSWORD": password}
        with pytest.raises(RuntimeError, match="EXPLICABLE_ADMIN_PASSWORD"):
            cli(os.environ.copy(), "pilot", str(CAR), "--url", server.url, "--admin", "lab-admin@example.org")
        report = json.loads(cli(env, "pilot", str(CAR), "--url", server.url, "--admin", "lab-admin@example.org",
                                "--participants", "8", "--test-participants", "3", "--noise", "0", "--seed", "1",
                                "--true-human", str(path), "--out", str(tmp_path / "pilot"),
                                "--search-seconds", "10", "--algorithm", "decision_tree", "--json"))
    assert report["edits"]["not_expressible"] == ["leftlightoff: cost 1 -> 3"]
    assert report["edits"]["missed"] == report["edits"]["not_expressible"]
    assert all(q["recovered"] for q in report["questions"] if q["true_answer"] is not None)
    assert "leftlightoff: cost 1 -&gt; 3" in (tmp_path / "pilot" / "report.html").read_text(encoding="utf-8")
