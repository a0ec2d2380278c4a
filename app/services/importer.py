"""Import a study package (`planner.study.load_study`) into the database as a new study version.

Re-importing an unchanged package is a no-op (the content hash matches the latest version);
a changed package becomes version n+1, so participants who started on version n keep exactly
the plans and texts they saw. Every plan is validated and its animation precomputed here, and
each plan gets its phase's `participants_per_plan` assignment slots ([settings.test] may give the
test phase another number than [settings]).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import Plan, PlanSlot, Problem, Study, StudyVersion
from app.services.animation import plan_animation
from planner.package_files import zip_folder

if TYPE_CHECKING:
    from planner.study import Study as StudyPackage


@dataclass(frozen=True)
class ImportResult:
    slug: str
    status: Literal["created", "updated", "unchanged", "skipped"]
    version: int | None
    problems: int
    plans: int
    source: str

    def as_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def load_package(path: str | Path) -> StudyPackage:
    """Load and validate a study folder (raises planner errors on bad input)."""
    from planner.study import load_study

    return load_study(path)


def database_has_studies(session: Session) -> bool:
    return session.scalar(select(func.count()).select_from(Study)) > 0


def content_hash(package: StudyPackage) -> str:
    """A hash of everything a participant or an analysis could see of the package."""
    content = {
        "slug": package.slug,
        "name": package.name,
        "description": package.description,
        "instructions": package.instructions,
        "consent": package.consent,
        "threshold": package.threshold,
        "settings": _settings_as_written(package),
        "robot": package.robot_text,
        "human": package.human_text,
        "mapping": package.mapping_text,
        "questionnaire": package.questionnaire_text,
        "problems": [(p.name, p.split, p.text) for p in package.problems],
        "plans": [(p.id, p.problem, list(p.steps), p.text) for p in package.plans],
    }
    if package.phase_texts:
        content["phase_texts"] = _phase_texts(package)
    if package.wording_text:  # only then: a package without wording.toml keeps the hash it had
        content["wording"] = package.wording_text
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()


def _settings_as_written(package: StudyPackage) -> dict[str, Any]:
    """The settings for the hash. A package without per-phase settings hashes as it did before
    they existed, so re-importing it after an upgrade is still "unchanged" (a new version would
    give every plan a fresh set of slots)."""
    settings = dataclasses.asdict(package.settings)
    if not settings.get("phases"):
        settings.pop("phases", None)
    return settings


def _phase_texts(package: StudyPackage) -> dict[str, dict[str, str]]:
    return {phase: dict(texts) for phase, texts in package.phase_texts.items()}


def questionnaire_json(package: StudyPackage) -> list[dict[str, Any]]:
    """What the questionnaire page renders (the edits stay in the stored TOML text)."""
    return [
        {
            "id": q.id,
            "text": q.text,
            "kind": q.kind,
            "options": [{"value": o.value, "label": o.label} for o in q.options],
        }
        for q in package.questionnaire
    ]


def import_package(session: Session, package: StudyPackage) -> ImportResult:
    """Store `package` (inside the caller's write transaction); see the module docstring."""
    digest = content_hash(package)
    study = session.scalar(select(Study).where(Study.slug == package.slug))
    if study is None:
        study = Study(slug=package.slug)
        session.add(study)
        session.flush()
        number, status = 1, "created"
    else:
        latest = session.scalar(
            select(StudyVersion).where(StudyVersion.study_id == study.id).order_by(StudyVersion.number.desc())
        )
        if latest is not None and latest.content_hash == digest:
            return ImportResult(package.slug, "unchanged", latest.number, len(package.problems),
                                len(package.plans), str(package.root))
        number, status = (latest.number + 1 if latest else 1), "updated"
    version = StudyVersion(
        study_id=study.id,
        number=number,
        content_hash=digest,
        name=package.name,
        description=package.description,
        instructions=package.instructions,
        consent=package.consent,
        threshold=package.threshold,
        settings=dataclasses.asdict(package.settings),
        robot_text=package.robot_text,
        human_text=package.human_text,
        mapping_text=package.mapping_text,
        questionnaire_text=package.questionnaire_text,
        questionnaire=questionnaire_json(package),
        phase_texts=_phase_texts(package),
        source_path=str(package.root),
        wording_text=package.wording_text,
        wording=[[predicate, template] for predicate, template in package.wording.items()],
        package_zip=zip_folder(package.root),
    )
    session.add(version)
    session.flush()
    problems = {}
    for sp in package.problems:
        row = Problem(study_version_id=version.id, name=sp.name, split=sp.split, text=sp.text)
        session.add(row)
        problems[sp.name] = (row, sp)
    session.flush()
    for cp in package.plans:
        row, sp = problems[cp.problem]
        animation, cost = plan_animation(package.robot, sp.problem, cp.steps, source=str(cp.path))
        plan = Plan(study_version_id=version.id, problem_id=row.id, key=cp.id, phase=sp.split,
                    steps=list(cp.steps), cost=cost, text=cp.text, animation=animation)
        session.add(plan)
        session.flush()
        slots = package.settings.phase(sp.split).participants_per_plan
        session.add_all(PlanSlot(plan_id=plan.id, slot_no=n) for n in range(1, slots + 1))
    session.flush()
    return ImportResult(package.slug, status, number, len(package.problems), len(package.plans),
                        str(package.root))
