"""Wall time of the loop's jobs on both shipped studies: retrain, then generate every test problem.

    .venv/bin/python bench/loop.py [--studies car,delivery] [--participants 4] [--repeats 1]
                                   [--algorithm random_forest] [--time-limit 60] [--json]

Per study, in a fresh SQLite database: the study is imported, `--participants` simulated
participants' labels of every training plan are stored (planner.synthetic, rational-observer
criterion, noise 0.1, the reference-tally M_H), then the same job code `explicable study
retrain` and `explicable study generate` run (foreground runner, job rows and all) is timed:
retraining with `--algorithm` (the paper kept the random forest; `all` compares the four as
`train` does) and generation on every test problem with the default cost bound. Printed: the
median wall time of each over `--repeats`, and generation's seconds per test problem. The
first generation of a process includes numba's compilation of the search kernels; it is
reported apart (`first_generate_seconds`) so the medians compare like with like.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "jobs"))

from loop_support import import_study, insert_labels, simulated_rows  # noqa: E402

from app.config import Settings  # noqa: E402
from app.db import make_engine, make_session_factory  # noqa: E402
from app.jobs.runner import run_foreground  # noqa: E402
from app.migrate import upgrade  # noqa: E402
from app.services import generation, retraining  # noqa: E402
from app.services.jobs import get_job, start_job  # noqa: E402
from app.services.model_versions import approve_model  # noqa: E402
from app.services.study_package import load_stored  # noqa: E402


def _timed_job(settings: Settings, factory, kind: str, params: dict) -> tuple[float, dict]:  # type: ignore[no-untyped-def, type-arg]
    with factory() as session:
        job = start_job(session, settings, kind=kind, parameters=params, backend="foreground")
    started = time.perf_counter()
    status = run_foreground(factory, job.id)
    seconds = time.perf_counter() - started
    with factory() as session:
        view = get_job(session, job_id=job.id)
    if status != "succeeded":
        raise SystemExit(f"{kind} job {job.id} {status}: {view.error}")
    return seconds, view.result or {}


def bench_study(name: str, *, participants: int, repeats: int, algorithm: str | None, time_limit: float) -> dict:  # type: ignore[type-arg]
    with tempfile.TemporaryDirectory(prefix="explicable-bench-") as tmp:
        settings = Settings(environment="test", database_url=f"sqlite:///{tmp}/bench.db",
                            secret_key="bench-secret-" + "x" * 40)
        upgrade(settings)
        engine = make_engine(settings)
        factory = make_session_factory(engine)
        try:
            import_study(factory, name)
            labels = insert_labels(factory, name, simulated_rows(name, participants=participants))
            retrain, generate, first = [], [], None
            for _ in range(repeats):
                seconds, result = _timed_job(settings, factory, "retrain",
                                             retraining.parameters(study=name, algorithm=algorithm))
                retrain.append(seconds)
                with factory() as session:
                    study_id = load_stored(session, name).study_id
                    approve_model(session, study_id=study_id, number=result["model_version"], approved_by="bench")
                    params = generation.parameters(session, study=name, time_limit=time_limit)
                seconds, out = _timed_job(settings, factory, "generate", params)
                if first is None and name == _first_study[0]:
                    first = seconds
                    seconds, out = _timed_job(settings, factory, "generate", params)
                generate.append(seconds)
            problems = len(out["problems"])
            return {"study": name, "labels": labels, "samples": result["samples"], "algorithm": result["chosen"],
                    "heldout_r2": next(s["heldout_r2"] for s in result["scores"] if s["algorithm"] == result["chosen"]),
                    "retrain_seconds": statistics.median(retrain), "generate_seconds": statistics.median(generate),
                    "test_problems": problems, "generate_seconds_per_problem": statistics.median(generate) / problems,
                    "first_generate_seconds": first,
                    "picks_differing_from_optimal": sum(not p["pick_is_optimal"] for p in out["problems"].values())}
        finally:
            engine.dispose()


_first_study: list[str] = []


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--studies", default="car,delivery")
    parser.add_argument("--participants", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--algorithm", default="random_forest", help="one of train's algorithms, or 'all'")
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    names = [s for s in args.studies.split(",") if s]
    _first_study.append(names[0])
    rows = [bench_study(n, participants=args.participants, repeats=args.repeats,
                        algorithm=None if args.algorithm == "all" else args.algorithm, time_limit=args.time_limit)
            for n in names]
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"{'study':<10} {'labels':>6} {'samples':>7} {'algorithm':<14} {'R^2 out':>7} {'retrain s':>9} "
          f"{'generate s':>10} {'s/problem':>9} {'differ':>6}")
    for r in rows:
        print(f"{r['study']:<10} {r['labels']:>6} {r['samples']:>7} {r['algorithm']:<14} {r['heldout_r2']:7.3f} "
              f"{r['retrain_seconds']:9.2f} {r['generate_seconds']:10.2f} {r['generate_seconds_per_problem']:9.2f} "
              f"{r['picks_differing_from_optimal']:>3}/{r['test_problems']}")
    first = next((r["first_generate_seconds"] for r in rows if r["first_generate_seconds"] is not None), None)
    if first is not None:
        print(f"first generation of the process (includes numba compilation): {first:.2f} s")


if __name__ == "__main__":
    main()
