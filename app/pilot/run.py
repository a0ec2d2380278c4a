"""A whole pilot: the study's loop with simulated participants, through a real server's pages.

Stages, each timed: `setup` (a fresh local server and admin, or log in to the given one; import
the study when it is not there), `train` (N participants at once), `human_model` (aggregate and
approve), `retrain`, `generate`, `publish` (the loop's jobs, started and watched from the
console), `test` (M participants on the published plans), `report` (the export read back and
compared with M_H*). The report's numbers come from the study's export, never from the pilot's
own memory of what its participants did, so they are what a researcher would analyse.
"""

from __future__ import annotations

import csv
import io
import json
import os
import secrets
import shutil
import time
import zipfile
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.pilot.browser import FormBrowser, PilotHTTPError
from app.pilot.console import AdminConsole
from app.pilot.crowd import run_crowd
from app.pilot.report import PilotReport, question_rows, write_report
from app.pilot.server import cli, local_server
from planner.pddl import parse_domain
from planner.simulated_participants import TrueModel, population
from planner.study import Study, load_study, reference_human
from planner.truth import edit_recovery

__all__ = ["PilotConfig", "run_pilot"]

PILOT_ADMIN = "pilot-admin@localhost"


@dataclass(frozen=True)
class PilotConfig:
    study: Path
    participants: int = 20
    test_participants: int = 10
    noise: float = 0.1
    seed: int = 0
    out: Path = Path("pilot")
    true_human: Path | None = None
    mix: tuple[tuple[Path, float], ...] = ()
    url: str | None = None
    admin: str | None = None
    concurrency: int = 8
    dwell: tuple[float, float] = (0.0, 0.02)
    algorithm: str | None = None     # retrain with this one; None: the best held-out R^2 of all


@dataclass
class _Clock:
    """Times each stage and tells the caller when one starts and how far it has got."""

    seconds: dict[str, float] = field(default_factory=dict)
    on_stage: Callable[[str], None] | None = None
    on_progress: Callable[[str, float], None] | None = None
    current: str = ""

    def progress(self, fraction: float) -> None:
        if self.on_progress is not None:
            self.on_progress(self.current, fraction)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        self.current = name
        if self.on_stage is not None:
            self.on_stage(name)
        started = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = round(time.perf_counter() - started, 3)


def true_models(study: Study, config: PilotConfig) -> list[tuple[TrueModel, float]]:
    """M_H* (default: the base M_H with the reference tally's kept answers) and the mix."""
    def model(name: str, path: Path | None) -> TrueModel:
        domain = reference_human(study)[0] if path is None else parse_domain(path.read_text(encoding="utf-8"),
                                                                            str(path))
        return TrueModel.of(name, domain, robot=study.robot, base=study.human, mapping=study.mapping,
                            questions=study.questionnaire)

    main = model(config.true_human.name if config.true_human else "reference answers", config.true_human)
    return [(main, 1.0)] + [(model(path.name, path), share) for path, share in config.mix]


@dataclass(frozen=True)
class _Target:
    url: str
    email: str
    password: str


@contextmanager
def _server(config: PilotConfig) -> Iterator[_Target]:
    """The server to pilot on: `config.url` with its admin (password in EXPLICABLE_ADMIN_PASSWORD),
    or a fresh local server with an admin of its own."""
    if config.url is not None:
        password = os.environ.get("EXPLICABLE_ADMIN_PASSWORD", "")
        if not config.admin or not password:
            raise ValueError("piloting on --url needs --admin EMAIL, an admin account on that server, and its "
                             "password in the environment variable EXPLICABLE_ADMIN_PASSWORD")
        yield _Target(config.url.rstrip("/"), config.admin, password)
        return
    password = secrets.token_urlsafe(18)
    folder = config.out / "server"
    if folder.exists():  # the pilot's own database from an earlier run: every pilot starts afresh
        shutil.rmtree(folder)
    with local_server(folder) as server:
        cli(server.env, "user", "create", PILOT_ADMIN, "--role", "admin", "--password-stdin", stdin=password + "\n")
        yield _Target(server.url, PILOT_ADMIN, password)


def console_loop(console: AdminConsole, slug: str, clock: _Clock, *, time_limit: float,
                 algorithm: str | None = None) -> dict[str, Any]:
    """Retrain, approve the model, generate and publish as an admin does on the console's
    "Models and plans" page: each step a form, each job watched on its page until it is done."""
    with clock.stage("retrain"):
        result = console.wait_job(console.retrain(slug, algorithm=algorithm), on_progress=clock.progress)["result"] or {}
    chosen = next((s for s in result.get("scores", []) if s["algorithm"] == result.get("chosen")), {})
    console.approve_model(slug, int(result["model_version"]))
    with clock.stage("generate"):
        generation = console.wait_job(console.generate(slug, time_limit=time_limit), timeout=3600 + 30 * time_limit,
                                      on_progress=clock.progress)
    with clock.stage("publish"):
        console.publish(slug, int(generation["id"]), switch_phase=False)
    return {"heldout_r2": chosen.get("heldout_r2"), "algorithm": result.get("chosen"),
            "model_version": result.get("model_version"), "generation_job": generation["id"]}


def run_pilot(config: PilotConfig, *, on_stage: Callable[[str], None] | None = None,
              on_progress: Callable[[str, float], None] | None = None,
              search_seconds: float = 60.0) -> dict[str, Any]:
    """Run the pilot and write its report into `config.out`; the report's JSON. `on_stage` hears
    each stage's name as it starts, `on_progress` (stage, fraction) how far the crowds and the
    loop's jobs have got."""
    study = load_study(config.study)
    slug = study.slug
    clock = _Clock(on_stage=on_stage, on_progress=on_progress)
    models = true_models(study, config)
    problems = [p.problem for p in study.problems]
    with ExitStack() as stack:
        with clock.stage("setup"):
            target = stack.enter_context(_server(config))
            url = target.url
            console = AdminConsole(stack.enter_context(FormBrowser.connect(url)))
            console.login(target.email, target.password)
            if not console.has_study(slug):
                console.import_package(config.study)
            console.switch_phase(slug, "train")
        with clock.stage("train"):
            people = population(models, config.participants, noise=config.noise, seed=config.seed)
            run_crowd(url, slug=slug, people=people, problems=problems, pid_prefix=f"pilot-train-{config.seed}",
                      dwell=config.dwell, concurrency=config.concurrency, on_progress=clock.progress)
        with clock.stage("human_model"):
            console.approve_human_model(slug)
        model_meta = console_loop(console, slug, clock, time_limit=search_seconds, algorithm=config.algorithm)
        console.switch_phase(slug, "test")
        with clock.stage("test"):
            testers = population(models, config.test_participants, noise=config.noise, seed=config.seed + 1)
            run_crowd(url, slug=slug, people=testers, problems=problems, pid_prefix=f"pilot-test-{config.seed}",
                      dwell=config.dwell, concurrency=config.concurrency, on_progress=clock.progress)
        with clock.stage("report"):
            report = _report(study, models[0][0], console.export(slug), model_meta, config, clock)
    json_path, _ = write_report(report, config.out)
    return json.loads(json_path.read_text(encoding="utf-8"))


def _report(study: Study, truth: TrueModel, export: bytes, model_meta: dict[str, Any], config: PilotConfig,
            clock: _Clock) -> PilotReport:
    with zipfile.ZipFile(io.BytesIO(export)) as archive:
        # The export's files sit in one folder named after the study (car-export/labels.csv).
        root = os.path.commonpath(archive.namelist()) if archive.namelist() else ""
        files = {name[len(root):].lstrip("/"): name for name in archive.namelist()}

        def read(name: str) -> bytes:
            if name not in files:
                raise PilotHTTPError(f"the study's export has no {name}")
            return archive.read(files[name])

        versions = list(csv.DictReader(io.StringIO(read("human_models.csv").decode())))
        if not versions:
            raise PilotHTTPError("the study's export holds no approved human-model version")
        latest = max(versions, key=lambda r: int(r["version"]))
        recovered_text = read(f"human-models/human-model-v{latest['version']}.pddl").decode()
        results = json.loads(read("results.json"))
        figures = {name.rsplit("/", 1)[-1].removesuffix(".svg").replace("_", " "): read(name).decode()
                   for name in sorted(files) if name.startswith("results/") and name.endswith(".svg")}
    recovered = parse_domain(recovered_text, f"human-model-v{latest['version']}.pddl")
    kept = json.loads(latest["winners"]) if latest["winners"] else {}
    questions = question_rows([q.id for q in study.questionnaire], truth.answers, kept)
    settings = {"participants": config.participants, "test_participants": config.test_participants,
                "noise": config.noise, "seed": config.seed,
                "true_human": str(config.true_human) if config.true_human else "reference answers",
                "mix": [[str(p), s] for p, s in config.mix], "human_model_version": int(latest["version"])}
    return PilotReport(study=study.slug, settings=settings, questions=questions,
                       edits=edit_recovery(study.human, truth.domain, recovered, study.questionnaire),
                       heldout_r2=model_meta.get("heldout_r2"), results=results,
                       seconds=dict(clock.seconds), figures=figures)
