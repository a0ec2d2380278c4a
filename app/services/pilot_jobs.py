"""The pilot as a job: the study's whole loop with simulated participants, started from the
dashboard, on a throwaway server of its own (never the study's real database).

Parameters: `study` (slug), `participants`, `test_participants`, `noise`, `seed`,
`search_seconds`, `algorithm` (None: retrain picks the best of all four), and for a power curve `sweep` (participant counts) and `seeds` (repetitions
each). One task per pilot run, keyed `n{N}-s{seed}`, so a sweep's runs spread over the job
workers (on PostgreSQL, as many as the lab runs). Each task unpacks the study version's own
package (`StudyVersion.package_zip`) into a temporary folder and runs `app.pilot.run.run_pilot`
there, one participant at a time (a seed gives the same answers and human model; see the
README for what varies); its result is the
report's JSON and `report.html`, kept in the task row, so the report
is served from the database whichever machine ran it. The job's result is the sweep's table
and its power-curve figure (for a single run, the one row).
"""

from __future__ import annotations

import io
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path, PurePosixPath
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.errors import NotFound
from app.jobs.context import JobCancelled, TaskContext
from app.jobs.registry import JobKind, register
from app.models import JobTask, StudyVersion
from app.services.study_package import latest_version
from planner.errors import PlannerError

KIND = "pilot"
STAGES = ("setup", "train", "human_model", "retrain", "generate", "publish", "test", "report")
MAX_RUNS = 40


def parameters(*, study: str, participants: int = 20, test_participants: int = 10, noise: float = 0.1,
               seed: int = 0, search_seconds: float = 20.0, sweep: list[int] | None = None,
               seeds: int = 1, algorithm: str | None = None) -> dict[str, Any]:
    """The job's parameters, checked here (a bad count fails the form, not a worker)."""
    from planner.learning import ALGORITHMS

    if algorithm is not None and algorithm not in ALGORITHMS:
        raise PlannerError(f"unknown algorithm '{algorithm}'; choose from {', '.join(ALGORITHMS)}")
    counts = sorted(set(sweep)) if sweep else [participants]
    if not all(1 <= n <= 1000 for n in counts) or not 1 <= test_participants <= 1000:
        raise PlannerError("participant counts must be whole numbers from 1 to 1000")
    if not 0.0 <= noise <= 1.0:
        raise PlannerError("noise must be between 0 and 1")
    if not 1 <= seeds <= 20 or len(counts) * seeds > MAX_RUNS:
        raise PlannerError(f"a sweep runs at most {MAX_RUNS} pilots (counts x seeds)")
    return {"study": study, "participants": participants, "test_participants": test_participants,
            "noise": noise, "seed": seed, "search_seconds": search_seconds,
            "sweep": counts if sweep else None, "seeds": seeds, "algorithm": algorithm}


def run_keys(params: Mapping[str, Any]) -> list[str]:
    counts = params["sweep"] or [params["participants"]]
    return [f"n{n}-s{params['seed'] + k}" for n in counts for k in range(int(params["seeds"]))]


def _package(session: Session, slug: str) -> bytes:
    _, version = latest_version(session, slug)
    blob = session.scalar(select(StudyVersion.package_zip).where(StudyVersion.id == version.id))
    if not blob:
        raise PlannerError(f"study '{slug}' version {version.number} was imported before the platform kept "
                           "packages: import it again to pilot it from the console")
    return blob


def _split(session: Session, params: dict[str, Any]) -> list[str]:
    _package(session, params["study"])
    return run_keys(params)


def _unpack(blob: bytes, into: Path) -> Path:
    """The package folder inside `into` (the archive the platform itself made at import)."""
    with zipfile.ZipFile(io.BytesIO(blob)) as archive:
        names = archive.namelist()
        roots = {PurePosixPath(n).parts[0] for n in names}
        if len(roots) != 1 or any(".." in PurePosixPath(n).parts for n in names):
            raise PlannerError("the stored package archive is not one folder")
        archive.extractall(into)
    return into / roots.pop()


def _run(ctx: TaskContext, params: dict[str, Any], key: str) -> dict[str, Any]:
    from app.pilot.browser import PilotHTTPError
    from app.pilot.run import PilotConfig, run_pilot

    participants, seed = (int(part[1:]) for part in key.split("-"))
    with ctx.session_factory() as session:
        blob = _package(session, params["study"])
    done: list[str] = []

    def on_stage(name: str) -> None:
        ctx.check()
        done.append(name)
        on_progress(name, 0.0)

    def on_progress(name: str, fraction: float) -> None:
        at = STAGES.index(name) if name in STAGES else len(done) - 1
        ctx.progress(min(0.99, (at + fraction) / len(STAGES)), f"{key}: {name.replace('_', ' ')}")

    with tempfile.TemporaryDirectory(prefix="explicable-pilot-") as tmp:
        folder = _unpack(blob, Path(tmp) / "package")
        out = Path(tmp) / "out"
        config = PilotConfig(study=folder, participants=participants,
                             test_participants=int(params["test_participants"]), noise=float(params["noise"]),
                             seed=seed, out=out, algorithm=params.get("algorithm"), concurrency=1)
        try:
            with ctx.interruptible():
                report = run_pilot(config, on_stage=on_stage, on_progress=on_progress,
                                   search_seconds=float(params["search_seconds"]))
        except JobCancelled:
            return {"cancelled": True, "stages": done}
        except PilotHTTPError as exc:
            # The study's own loop broke at this N (e.g. the M_H recovered from a few answers makes a
            # training problem unsolvable, so retraining refuses): an outcome of the pilot, not a fault.
            ctx.log(f"{key}: the loop stopped at {done[-1] if done else 'setup'}: {exc}")
            return {"participants": participants, "seed": seed, "stage": done[-1] if done else "setup",
                    "error": str(exc)}
        html = (out / "report.html").read_text(encoding="utf-8")
    ctx.log(f"{key}: {report['questions_recovered']}/{report['questions_decided']} questions recovered, "
            f"held-out R^2 {report['heldout_r2']}")
    return {"participants": participants, "seed": seed, "report": report, "html": html}


def _conclude(_factory: Any, params: dict[str, Any], results: Mapping[str, dict[str, Any]],
              outcome: str) -> dict[str, Any]:
    from app.pilot.sweep import summarise

    rows = [{"key": key, "participants": r["participants"], "seed": r["seed"], **summarise(r["report"]),
             "seconds": r["report"]["seconds"]["total"]} if "report" in r else
            {"key": key, "participants": r["participants"], "seed": r["seed"], "stage": r["stage"], "error": r["error"]}
            for key, r in results.items() if "report" in r or "error" in r]
    return {"outcome": outcome, "study": params["study"], "runs": sorted(rows, key=lambda r: (r["participants"],
                                                                                               r["seed"]))}


PILOT = register(JobKind(KIND, "Pilot with simulated participants", _split, _run, _conclude))


def report_html(session: Session, *, job_id: int, key: str) -> str:
    """One pilot run's report.html, as its task stored it."""
    result = session.scalar(select(JobTask.result).where(JobTask.job_id == job_id, JobTask.key == key))
    if not result or "html" not in result:
        raise NotFound(f"job {job_id} has no finished pilot run '{key}'")
    return str(result["html"])


def report_rows(session: Session, *, job_id: int) -> list[dict[str, Any]]:
    """Each finished run's report JSON (without its HTML), or its `stage` and `error` where the
    study's loop stopped, in task order."""
    rows = session.scalars(select(JobTask.result).where(JobTask.job_id == job_id).order_by(JobTask.position))
    return [{k: v for k, v in r.items() if k != "html"} | {"key": f"n{r['participants']}-s{r['seed']}"}
            for r in rows if r and ("report" in r or "error" in r)]
