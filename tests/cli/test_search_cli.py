"""`explicable search` (app/cli/search.py): streamed JSON lines, final ranking, model checks."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from sklearn.ensemble import RandomForestRegressor
from typer.testing import CliRunner

from app.cli import cli
from planner.learning import FEATURES_VERSION, ModelMetadata, human_model_hash, library_versions, save_model
from planner.validate import validate

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "planner"))
from reconcile_fixtures import HUMAN, ROBOT, grid_problem, grid_tasks  # noqa: E402


@pytest.fixture()
def files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, Path]:
    monkeypatch.setenv("EXPLICABLE_MODEL_KEY", "test-key")
    paths = {"robot": tmp_path / "robot.pddl", "human": tmp_path / "human.pddl", "problem": tmp_path / "p.pddl"}
    paths["robot"].write_text(ROBOT)
    paths["human"].write_text(HUMAN)
    paths["problem"].write_text(grid_problem(3, 2, beacon_goal=True))
    rng = np.random.default_rng(0)
    X = rng.random((200, 3))
    est = RandomForestRegressor(n_estimators=20, max_depth=6, random_state=0).fit(X, 1 - X.mean(axis=1))
    for name, hashed in (("model", human_model_hash(HUMAN)), ("other", "0" * 64), ("anyone", None)):
        meta = ModelMetadata(FEATURES_VERSION, hashed, "t" * 64, "random_forest", {}, (), 200, 4, 4, 0,
                             library_versions(), "2026-01-01T00:00:00+00:00")
        paths[name] = save_model(tmp_path / name, est, meta)
    return paths


def _run(files: dict[str, Path], *extra: str, model: str = "model") -> tuple[int, str, str]:
    args = ["search", "--robot", str(files["robot"]), "--human", str(files["human"]),
            "--problem", str(files["problem"]), "--model", str(files[model]), *extra]
    result = CliRunner().invoke(cli, args)
    return result.exit_code, result.stdout, result.stderr


def test_json_lines_stream_improvements_then_a_final_ranked_set(files: dict[str, Path]) -> None:
    code, out, err = _run(files, "--max-cost", "7", "--max-nodes", "0", "--json")
    assert code == 0, err
    lines = [json.loads(line) for line in out.splitlines()]
    streamed, final = lines[:-1], lines[-1]
    assert streamed and final["final"] is True
    for line in streamed:
        assert set(line) == {"plan", "cost", "score", "nodes", "seconds"}
    scores = [line["score"] for line in streamed]
    assert all(a < b for a, b in zip(scores, scores[1:]))
    assert final["status"] == "complete"
    robot, _ = grid_tasks(3, 2, beacon_goal=True)
    ranked = final["candidates"]
    assert ranked[0]["score"] == scores[-1]
    assert [(-c["score"], c["cost"]) for c in ranked] == sorted((-c["score"], c["cost"]) for c in ranked)
    for c in ranked:
        assert validate(robot, c["plan"]).valid and c["cost"] <= 7
    optimal = final["optimal"]
    assert optimal["status"] == "solved" and optimal["cost"] == 4
    assert ranked[0]["score"] >= optimal["score"]


def test_budgets_reach_the_search(files: dict[str, Path]) -> None:
    code, out, _ = _run(files, "--max-cost", "9", "--max-solutions", "3", "--no-optimal", "--json")
    final = json.loads(out.splitlines()[-1])
    assert code == 0 and final["status"] == "solution_limit" and len(final["candidates"]) == 3
    assert final["optimal"] is None
    code, out, _ = _run(files, "--max-cost", "9", "--max-nodes", "5", "--no-optimal", "--json")
    final = json.loads(out.splitlines()[-1])
    assert final["status"] == "node_limit" and final["nodes"] == 5


def test_top_bounds_the_final_ranking_and_says_how_many_were_left_out(files: dict[str, Path]) -> None:
    args = ("--max-cost", "9", "--max-nodes", "0", "--max-solutions", "0", "--no-optimal", "--json")
    code, out, _ = _run(files, *args, "--top", "0")
    every = json.loads(out.splitlines()[-1])
    assert code == 0 and every["candidates_omitted"] == 0
    total = every["candidate_count"]
    assert total == len(every["candidates"]) > 100  # enough that the JSON default cuts
    code, out, _ = _run(files, *args)
    default = json.loads(out.splitlines()[-1])
    assert len(default["candidates"]) == 100
    assert default["candidate_count"] == total and default["candidates_omitted"] == total - 100

    def plans(line: dict) -> list:
        return [(c["plan"], c["score"], c["nodes"]) for c in line["candidates"]]

    assert plans(default) == plans(every)[:100]  # the best ones, in rank order
    code, out, _ = _run(files, *args, "--top", "3")
    three = json.loads(out.splitlines()[-1])
    assert plans(three) == plans(every)[:3] and three["candidates_omitted"] == total - 3
    code, out, _ = _run(files, "--max-cost", "9", "--max-nodes", "0", "--max-solutions", "0", "--no-optimal",
                        "--top", "2")
    assert code == 0
    listed = [line for line in out.splitlines() if line.startswith("  ") and ". score " in line]
    assert len(listed) == 2 and f"... and {total - 2} more (--top 0 lists all)" in out


def test_no_plan_within_the_bound_exits_1(files: dict[str, Path]) -> None:
    code, out, _ = _run(files, "--max-cost", "2", "--no-optimal", "--json")
    assert code == 1
    assert json.loads(out.splitlines()[-1])["candidates"] == []


def test_a_model_of_another_human_model_is_refused_unless_allowed(files: dict[str, Path]) -> None:
    code, _, err = _run(files, "--max-cost", "5", "--no-optimal", model="other")
    assert code == 2 and "--allow-model-mismatch" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    code, _, err = _run(files, "--max-cost", "5", "--no-optimal", "--allow-model-mismatch", model="other")
    assert code == 0 and err.startswith("warning: ")


def test_a_model_naming_no_human_model_warns(files: dict[str, Path]) -> None:
    code, out, err = _run(files, "--max-cost", "5", "--no-optimal", model="anyone")
    assert code == 0 and "names no M_H" in err
    assert "candidate(s)" in out


def test_bad_pddl_is_one_line_exit_2(files: dict[str, Path]) -> None:
    files["problem"].write_text("(define (problem broken")
    code, _, err = _run(files, "--max-cost", "5")
    assert code == 2 and "p.pddl:" in err and len(err.strip().splitlines()) == 1


def test_improvements_reach_stdout_while_the_search_still_runs(files: dict[str, Path]) -> None:
    """A real process: the first line must be readable long before the (3 s) search ends."""
    import os
    import subprocess
    import time

    files["problem"].write_text(grid_problem(5, 4, beacon_goal=True))  # far more plans than 3 s allow
    args = [sys.executable, "-c", "from app.cli import main; main()", "search", "--robot", str(files["robot"]),
            "--human", str(files["human"]), "--problem", str(files["problem"]), "--model", str(files["model"]),
            "--max-cost", "16", "--time-limit", "3", "--max-nodes", "0", "--max-solutions", "0", "--no-optimal", "--json"]
    start = time.monotonic()
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    assert proc.stdout is not None
    first = json.loads(proc.stdout.readline())
    first_at = time.monotonic() - start
    still_running = proc.poll() is None
    rest, _ = proc.communicate(timeout=120)
    total = time.monotonic() - start
    assert still_running and "plan" in first
    assert first_at < total - 1.0
    final = json.loads(rest.splitlines()[-1])
    assert final["final"] is True and final["status"] == "time_limit" and final["candidates"]
    assert proc.returncode == 0
