"""A stored study version as the planner's `Study`, rebuilt from the texts the database keeps.

Jobs work from the database, not from the folder a study was imported from (that folder may
have changed or be on another machine): the robot and human models, the mapping, the problems
and the plans are parsed again from the version's stored texts. The questionnaire is left out:
features, training and generation do not read it (aggregation has its own service).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.errors import NotFound
from app.models import Plan, Problem, Study, StudyVersion
from planner.mapping import ActionMapping, parse_mapping
from planner.pddl import parse_domain, parse_problem
from planner.study import CandidatePlan, StudyProblem
from planner.study import Study as PlannerStudy


@dataclass(frozen=True)
class StoredStudy:
    """A study's latest version: its ids, and the planner's view of it."""

    study_id: int
    slug: str
    version_id: int
    version_number: int
    settings: dict[str, object]
    package: PlannerStudy


def latest_version(session: Session, slug: str) -> tuple[Study, StudyVersion]:
    study = session.scalar(select(Study).where(Study.slug == slug))
    if study is None:
        raise NotFound(f"no study '{slug}' in the database (import it with `explicable study import`)")
    version = session.scalar(select(StudyVersion).where(StudyVersion.study_id == study.id)
                             .order_by(StudyVersion.number.desc()).limit(1))
    if version is None:
        raise NotFound(f"study '{slug}' has no version")
    return study, version


def load_stored(session: Session, slug: str) -> StoredStudy:
    """The planner `Study` of the latest version of `slug` (every plan, both phases)."""
    study, version = latest_version(session, slug)
    source = version.source_path or slug
    robot = parse_domain(version.robot_text, f"{source}/robot.pddl")
    human = parse_domain(version.human_text, f"{source}/human.pddl")
    mapping = (parse_mapping(version.mapping_text, f"{source}/mapping.toml") if version.mapping_text
               else ActionMapping())
    problems = []
    for row in session.scalars(select(Problem).where(Problem.study_version_id == version.id).order_by(Problem.id)):
        path = Path(source) / "problems" / row.split / f"{row.name}.pddl"
        problems.append(StudyProblem(row.name, row.split, path, row.text,  # type: ignore[arg-type]
                                     parse_problem(row.text, str(path), robot)))
    names = {p.id: p.name for p in session.scalars(select(Problem).where(Problem.study_version_id == version.id))}
    plans = tuple(CandidatePlan(p.key, names[p.problem_id], tuple(p.steps), Path(source) / "plans" / f"{p.key}.plan",
                                p.text)
                  for p in session.scalars(select(Plan).where(Plan.study_version_id == version.id).order_by(Plan.id)))
    package = PlannerStudy(
        slug=slug, name=version.name, description=version.description, instructions=version.instructions,
        consent=version.consent, threshold=version.threshold, settings=_settings(version.settings),
        root=Path(source), robot_text=version.robot_text, human_text=version.human_text, robot=robot,
        human=human, mapping=mapping, mapping_text=version.mapping_text, problems=tuple(problems),
        questionnaire=(), questionnaire_text=version.questionnaire_text, plans=plans)
    return StoredStudy(study.id, slug, version.id, version.number, dict(version.settings), package)


def _settings(stored: dict[str, object]):  # type: ignore[no-untyped-def]
    """The planner's StudySettings from the stored dict (fields it does not know are skipped)."""
    import dataclasses

    from planner.study import StudySettings

    known = {f.name for f in dataclasses.fields(StudySettings)}
    return StudySettings(**{k: v for k, v in stored.items() if k in known})
