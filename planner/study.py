"""Load and validate a study package: one folder holding everything a study of explicability needs.

Layout (documented for researchers in README.md, "Study packages"):

    study.toml           name, description, instructions, consent, threshold, [settings],
                         and per phase [train]/[test] texts and [settings.train]/[settings.test]
    robot.pddl           M_R, the robot's own model
    human.pddl           M_H as the domain modeller wrote it before the questionnaire
    mapping.toml         M_H action schema -> M_R schema(s)            (optional: identity)
    questionnaire.toml   [[questions]] with the M_H edits of each answer  (optional: none)
    wording.toml         [predicates] sentence templates for participants (optional: generic)
    problems/train/*.pddl, problems/test/*.pddl   the split is the folder
    plans/*.plan         candidate robot plans, `<problem>.<label>.plan`, IPC format (optional)

`load_study` checks everything a study run would otherwise trip over later: both models and every
problem parse (problems against both models), the mapping names real schemas, every answer's
edits apply to the base M_H (alone, and together with every answer of every other question), every
wording template names a real predicate and only its arguments, and every shipped plan is a valid
M_R plan of its problem. Faults raise `StudyError` naming the file
(and the question for questionnaire faults) or `PDDLError` with file, line and column.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

from planner.aggregate import DEFAULT_THRESHOLD, aggregate, check_threshold, winning_edits
from planner.edits import apply_edits
from planner.errors import MappingError, PlanFormatError, StudyError
from planner.grounding import ground
from planner.mapping import ActionMapping, parse_mapping
from planner.package_files import no_unknown_keys, parse_toml, read_text, string_value
from planner.pddl.model import Domain, Problem
from planner.pddl.parser import parse_domain, parse_problem
from planner.plans import parse_plan
from planner.questionnaire import Question, answer_edits, human_schemas, parse_questionnaire
from planner.validate import validate
from planner.wording import WORDING_FILE, parse_wording

__all__ = [
    "CandidatePlan", "DEFAULT_SETTINGS", "PHASE_SETTING_KEYS", "PHASE_TEXT_KEYS", "PhaseSettings", "RENDERERS",
    "SPLITS", "Study", "StudyProblem", "StudySettings", "human_model", "load_study", "phase_settings",
    "reference_human",
]

SPLITS = ("train", "test")
RENDERERS = ("car", "delivery", "generic")


@dataclass(frozen=True)
class StudyProblem:
    name: str                   # file stem, e.g. "lane-change-1"
    split: Literal["train", "test"]
    path: Path
    text: str                   # the PDDL source as shipped
    problem: Problem            # parsed against the robot domain


@dataclass(frozen=True)
class CandidatePlan:
    id: str                     # unique within the study, e.g. "lane-change-1.explicable"
    problem: str                # StudyProblem.name
    steps: tuple[str, ...]      # "name arg1 arg2" lower-case
    path: Path
    text: str


# The settings a phase may set for itself in [settings.train] / [settings.test].
PHASE_SETTING_KEYS = ("plans_per_participant", "participants_per_plan", "lease_minutes")
# The texts a phase may replace in [train] / [test]: the test phase has no questionnaire, so its
# consent and instructions must not promise one.
PHASE_TEXT_KEYS = ("consent", "instructions")


@dataclass(frozen=True)
class PhaseSettings:
    """How one phase assigns plans: [settings] with that phase's own table over it."""

    plans_per_participant: int
    participants_per_plan: int
    lease_minutes: int


@dataclass(frozen=True)
class StudySettings:
    plans_per_participant: int = 8
    participants_per_plan: int = 4
    lease_minutes: int = 30
    completion_code: str | None = None
    redirect_url: str | None = None
    renderer: str = "generic"   # "car", "delivery" or "generic": which SVG renderer draws plans
    # [settings.train] / [settings.test] as written: phase -> key -> value (only keys given there).
    phases: Mapping[str, Mapping[str, int]] = field(default_factory=dict)

    def phase(self, name: str) -> PhaseSettings:
        """The settings participants of phase `name` ("train" or "test") are assigned by."""
        return phase_settings(dataclasses.asdict(self), name)


#: The settings of a study.toml without [settings]; the platform's one copy of these defaults.
DEFAULT_SETTINGS = StudySettings()


def phase_settings(settings: Mapping[str, Any], phase: str) -> PhaseSettings:
    """Phase `phase`'s settings from a settings mapping as `dataclasses.asdict(StudySettings)`
    stores it (the web platform keeps that JSON with each study version): the phase's own value
    of each key, else the study-wide one, else the default. Mappings stored before per-phase
    settings existed have no "phases" and read as the study-wide values."""
    if phase not in SPLITS:
        raise StudyError(f"unknown phase {phase!r} (expected one of {', '.join(SPLITS)})")
    own = (settings.get("phases") or {}).get(phase) or {}
    defaults = DEFAULT_SETTINGS
    return PhaseSettings(**{key: int(own.get(key, settings.get(key, getattr(defaults, key))))
                            for key in PHASE_SETTING_KEYS})


@dataclass(frozen=True)
class Study:
    slug: str                   # folder name, e.g. "car"; used in URLs /s/{slug}
    name: str
    description: str
    instructions: str           # shown to participants before labelling
    consent: str                # consent text
    threshold: float            # aggregation threshold, default 0.7
    settings: StudySettings
    root: Path
    robot_text: str
    human_text: str
    robot: Domain
    human: Domain
    mapping: ActionMapping      # planner.mapping.ActionMapping
    mapping_text: str
    problems: tuple[StudyProblem, ...]
    questionnaire: tuple[Question, ...]
    questionnaire_text: str
    plans: tuple[CandidatePlan, ...]
    # Published answer counts (questionnaire.toml `reference_tally`): question id -> option -> n.
    reference_tally: Mapping[str, Mapping[str, int]] = field(default_factory=lambda: MappingProxyType({}))
    # wording.toml: predicate -> sentence template, in the order facts are listed to participants.
    wording: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    wording_text: str = ""
    # [train] / [test] texts as written: phase -> "consent" | "instructions" -> text.
    phase_texts: Mapping[str, Mapping[str, str]] = field(default_factory=lambda: MappingProxyType({}))

    def text_for(self, key: Literal["consent", "instructions"], phase: str) -> str:
        """The consent or instructions participants of `phase` read: the phase's own, else the
        study-wide text."""
        return self.phase_texts.get(phase, {}).get(key) or getattr(self, key)

    def problem(self, name: str) -> StudyProblem:
        for p in self.problems:
            if p.name == name:
                return p
        raise StudyError(f"study '{self.slug}' has no problem '{name}'")

    def plans_for(self, problem: str) -> tuple[CandidatePlan, ...]:
        return tuple(p for p in self.plans if p.problem == problem)


STUDY_KEYS = {"name", "description", "instructions", "consent", "threshold", "settings", *SPLITS}
SETTINGS_KEYS = {"plans_per_participant", "participants_per_plan", "lease_minutes", "completion_code",
                 "redirect_url", "renderer", *SPLITS}


def load_study(path: str | Path) -> Study:
    """Load the study package in folder `path`; see the module docstring for what is checked."""
    root = Path(path)
    if not root.is_dir():
        raise StudyError(f"{root}: not a study folder (expected a directory with study.toml)")
    meta_path = root / "study.toml"
    meta = parse_toml(read_text(meta_path), meta_path)
    no_unknown_keys(meta, STUDY_KEYS, str(meta_path))
    name = string_value(meta, "name", meta_path, required=True)
    threshold = meta.get("threshold", DEFAULT_THRESHOLD)
    try:
        check_threshold(threshold)
    except StudyError as exc:
        raise StudyError(f"{meta_path}: {exc}") from None
    settings = _settings(meta.get("settings", {}), meta_path)
    phase_texts = _phase_texts(meta, meta_path)

    robot_text, robot = _domain(root / "robot.pddl")
    human_text, human = _domain(root / "human.pddl")
    if robot.name != human.name:
        raise StudyError(f"{root / 'human.pddl'}: domain '{human.name}' must have the robot model's name "
                         f"'{robot.name}', because both models read the same problem files")

    q_path = root / "questionnaire.toml"
    q_text = read_text(q_path) if q_path.exists() else ""
    questionnaire = parse_questionnaire(parse_toml(q_text, q_path), q_path, human)
    questions = questionnaire.questions

    m_path = root / "mapping.toml"
    mapping_text = read_text(m_path) if m_path.exists() else ""
    mapping = _mapping(mapping_text, m_path, robot, human, questions)

    w_path = root / WORDING_FILE
    wording_text = read_text(w_path) if w_path.exists() else ""
    wording = parse_wording(parse_toml(wording_text, w_path), w_path, (robot, human))

    problems = _problems(root / "problems", robot, human)
    plans = _plans(root / "plans", robot, problems)

    return Study(
        slug=root.resolve().name, name=name,
        description=string_value(meta, "description", meta_path),
        instructions=string_value(meta, "instructions", meta_path),
        consent=string_value(meta, "consent", meta_path),
        threshold=float(threshold), settings=settings, root=root,
        robot_text=robot_text, human_text=human_text, robot=robot, human=human,
        mapping=mapping, mapping_text=mapping_text, problems=problems,
        questionnaire=questions, questionnaire_text=q_text, plans=plans,
        reference_tally=questionnaire.reference_tally, wording=wording, wording_text=wording_text,
        phase_texts=MappingProxyType({k: MappingProxyType(v) for k, v in phase_texts.items()}),
    )


def human_model(study: Study, answers: Mapping[str, str]) -> Domain:
    """The base M_H with the edits of the given answers (question id -> option value) applied,
    in questionnaire order. Questions without an answer keep the base model's assumption."""
    try:
        edits = answer_edits(study.questionnaire, answers)
    except StudyError as exc:
        raise StudyError(f"study '{study.slug}': {exc}") from None
    return apply_edits(study.human, edits)


def reference_human(study: Study) -> tuple[Domain, tuple[str, ...]]:
    """M_H after the published answers (`reference_tally`) at the study's threshold, and the ids
    of the questions whose answers were applied. Without a reference tally: the base M_H."""
    if not study.reference_tally:
        return study.human, ()
    result = aggregate(study.questionnaire, study.reference_tally, study.threshold)
    return apply_edits(study.human, winning_edits(study.questionnaire, result)), result.kept()


# ---------------------------------------------------------------------------------- study.toml

def _settings(table: Any, where: Path) -> StudySettings:
    if not isinstance(table, dict):
        raise StudyError(f"{where}: [settings] must be a table")
    no_unknown_keys(table, SETTINGS_KEYS, f"{where} [settings]")
    defaults = DEFAULT_SETTINGS
    values: dict[str, Any] = {}
    for key in PHASE_SETTING_KEYS:
        values[key] = _positive_int(table.get(key, getattr(defaults, key)), key, f"{where} [settings]")
    for key in ("completion_code", "redirect_url"):
        v = table.get(key)
        if v is not None and (not isinstance(v, str) or not v.strip()):
            raise StudyError(f"{where} [settings]: '{key}' must be a non-empty string when given")
        values[key] = v
    url = values["redirect_url"]
    if url is not None and not url.startswith(("http://", "https://")):
        raise StudyError(f"{where} [settings]: 'redirect_url' must start with http:// or https://")
    renderer = table.get("renderer", defaults.renderer)
    if renderer not in RENDERERS:
        raise StudyError(f"{where} [settings]: 'renderer' must be one of {', '.join(RENDERERS)}, got {renderer!r}")
    values["renderer"] = renderer
    values["phases"] = {phase: _phase_table(table[phase], f"{where} [settings.{phase}]")
                        for phase in SPLITS if phase in table}
    return StudySettings(**values)


def _positive_int(value: Any, key: str, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise StudyError(f"{where}: '{key}' must be a positive integer, got {value!r}")
    return value


def _phase_table(table: Any, where: str) -> dict[str, int]:
    """[settings.train] or [settings.test]: the keys that phase sets for itself."""
    if not isinstance(table, dict):
        raise StudyError(f"{where}: must be a table of {', '.join(PHASE_SETTING_KEYS)}")
    no_unknown_keys(table, set(PHASE_SETTING_KEYS), where)
    return {key: _positive_int(table[key], key, where) for key in PHASE_SETTING_KEYS if key in table}


def _phase_texts(meta: Mapping[str, Any], where: Path) -> dict[str, dict[str, str]]:
    """[train] / [test]: a consent or instructions text for one phase only."""
    texts: dict[str, dict[str, str]] = {}
    for phase in SPLITS:
        table = meta.get(phase)
        if table is None:
            continue
        section = f"{where} [{phase}]"
        if not isinstance(table, dict):
            raise StudyError(f"{section}: must be a table of {', '.join(PHASE_TEXT_KEYS)}")
        no_unknown_keys(table, set(PHASE_TEXT_KEYS), section)
        texts[phase] = {key: string_value(table, key, section, required=True) for key in PHASE_TEXT_KEYS if key in table}
    return texts


def _domain(path: Path) -> tuple[str, Domain]:
    text = read_text(path)
    return text, parse_domain(text, str(path))


# ---------------------------------------------------------------------------------- mapping

def _mapping(text: str, path: Path, robot: Domain, human: Domain, questions: tuple[Question, ...]) -> ActionMapping:
    if not text:
        return ActionMapping()
    try:
        mapping = parse_mapping(text, str(path))
    except MappingError as exc:
        raise StudyError(str(exc)) from None
    human_params = human_schemas(questions, human)
    for r, h in mapping.robot_to_human.items():
        ra = robot.action(r)
        if ra is None:
            raise StudyError(f"{path}: robot action '{r}' (mapped from '{h}') is not in robot.pddl")
        if h not in human_params:
            raise StudyError(f"{path}: human action '{h}' is neither in human.pddl nor added by an answer "
                             "of questionnaire.toml")
        if human_params[h] != len(ra.parameters):
            raise StudyError(f"{path}: '{h}' takes {human_params[h]} parameter(s) but robot action '{r}' "
                             f"takes {len(ra.parameters)}")
    return mapping


# ---------------------------------------------------------------------------------- problems, plans

def _problems(folder: Path, robot: Domain, human: Domain) -> tuple[StudyProblem, ...]:
    if not folder.is_dir():
        raise StudyError(f"{folder}: missing (put problems in problems/train/ and problems/test/)")
    for entry in sorted(folder.iterdir()):
        if entry.is_file() or (entry.is_dir() and entry.name not in SPLITS):
            raise StudyError(f"{entry}: problems go in problems/train/ or problems/test/")
    problems: list[StudyProblem] = []
    for split in SPLITS:
        sub = folder / split
        if not sub.is_dir():
            continue
        for p in sorted(sub.iterdir()):
            if p.suffix != ".pddl" or not p.is_file():
                raise StudyError(f"{p}: only .pddl problem files belong in {sub}")
            if any(q.name == p.stem for q in problems):
                raise StudyError(f"{p}: a problem named '{p.stem}' already exists in another split")
            text = read_text(p)
            problem = parse_problem(text, str(p), robot)
            parse_problem(text, str(p), human)  # the same objects and facts must make sense to M_H
            problems.append(StudyProblem(p.stem, split, p, text, problem))  # type: ignore[arg-type]
    if not problems:
        raise StudyError(f"{folder}: no problems (expected .pddl files in problems/train/ or problems/test/)")
    return tuple(problems)


def _plans(folder: Path, robot: Domain, problems: tuple[StudyProblem, ...]) -> tuple[CandidatePlan, ...]:
    if not folder.exists():
        return ()
    by_name = {p.name: p for p in problems}
    tasks: dict[str, Any] = {}
    plans: list[CandidatePlan] = []
    for path in sorted(folder.iterdir()):
        if path.suffix != ".plan" or not path.is_file():
            raise StudyError(f"{path}: plans/ holds only '<problem>.<label>.plan' files")
        problem_name = path.stem.split(".", 1)[0]
        if problem_name not in by_name or "." not in path.stem:
            raise StudyError(f"{path}: a plan file is named '<problem>.<label>.plan' after one of the "
                             f"study's problems; '{problem_name}' is not one")
        text = read_text(path)
        try:
            steps = parse_plan(text, str(path))
        except PlanFormatError as exc:
            raise StudyError(str(exc)) from None
        task = tasks.get(problem_name)
        if task is None:
            task = tasks[problem_name] = ground(robot, by_name[problem_name].problem)
        result = validate(task, steps)
        if not result.valid:
            raise StudyError(f"{path}: not a valid robot plan for '{problem_name}': {result.message}")
        plans.append(CandidatePlan(path.stem, problem_name, tuple(result.steps), path, text))
    return tuple(plans)
