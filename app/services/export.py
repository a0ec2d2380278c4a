"""A study's data as files a researcher can analyse and archive, reproducibly.

Each table is written twice, as CSV and as JSON Lines (typed values), and named by what it holds:

    participants   one row per participant (pseudonymous ids; Prolific ids only when asked for)
    assignments    one row per plan given to a participant
    labels         one row per labelled action: the input of `explicable features`
    scores         one row per submitted (plan, participant): the fraction labelled explicable
    answers        one row per questionnaire answer
    human_models   one row per approved human-model version (its PDDL under human-models/)

with `codebook.csv` (every column of every file: type, unit, meaning) and `manifest.json` (study,
study version, filters, export time, software version, and per file its rows and sha256). Rows
come in a fixed order and values print the same way each time, so exporting twice gives the same
files apart from the export time in the manifest. Every participant row says its phase, so test
and training data never mix silently.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import zipfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.errors import InvalidInput, NotFound
from app.models import (
    Assignment,
    HumanModelVersion,
    Label,
    Participant,
    Plan,
    Problem,
    QuestionnaireAnswer,
    Study,
    StudyVersion,
    utcnow,
)
from app.services.dashboard import pseudonym

PHASES = ("train", "test")


@dataclass(frozen=True)
class Column:
    name: str
    type: str           # integer, number, string, timestamp, boolean, json
    unit: str           # "" when the column has none
    meaning: str


def _c(name: str, type_: str, meaning: str, unit: str = "") -> Column:
    return Column(name, type_, unit, meaning)


_PARTICIPANT = _c("participant", "string", "pseudonymous participant id (P + database number), the same in every file")
_PHASE = _c("phase", "string", "train (labelling + questionnaire) or test (labelling only)")
_VERSION = _c("study_version", "integer", "the study package version the participant took part in")
_TS = "ISO 8601 UTC"

TABLES: dict[str, tuple[str, tuple[Column, ...]]] = {
    "participants": ("one row per participant", (
        _PARTICIPANT, _PHASE, _VERSION,
        _c("stage", "string", "where the participant is: instructions, labelling, questionnaire, completed, "
           "no_places"),
        _c("consented_at", "timestamp", "when they consented", _TS),
        _c("started_at", "timestamp", "when they left the instructions (empty: never)", _TS),
        _c("completed_at", "timestamp", "when they finished (empty: not yet)", _TS),
        _c("plans_assigned", "integer", "plans given to them (lapsed ones included)", "plans"),
        _c("plans_submitted", "integer", "plans they submitted", "plans"),
    )),
    "assignments": ("one row per plan given to a participant", (
        _PARTICIPANT, _PHASE, _VERSION,
        _c("problem", "string", "the planning problem"),
        _c("plan_id", "string", "the plan, <problem>.<label>"),
        _c("position", "integer", "its place in the participant's order (1 = first)"),
        _c("status", "string", "completed (submitted), active (in progress), lapsed (lease expired, slot freed)"),
        _c("assigned_at", "timestamp", "when it was given", _TS),
        _c("completed_at", "timestamp", "when it was submitted (empty: not submitted)", _TS),
    )),
    "labels": ("one row per labelled action (the input of `explicable features`)", (
        _c("problem", "string", "the planning problem"),
        _c("plan_id", "string", "the plan, <problem>.<label>"),
        _PARTICIPANT,
        _c("step", "integer", "the action's place in the plan (1 = first)"),
        _c("action", "string", "the ground action, lower-case"),
        _c("label", "integer", "1 explicable, 0 inexplicable"),
        _VERSION, _PHASE,
        _c("assignment_status", "string", "status of the plan's assignment (see assignments.csv)"),
        _c("shown_at", "timestamp", "when the step was first shown", _TS),
        _c("labelled_at", "timestamp", "when it was first labelled", _TS),
        _c("updated_at", "timestamp", "when the label last changed", _TS),
        _c("changes", "integer", "changes of mind before submission", "changes"),
    )),
    "scores": ("one row per submitted (plan, participant)", (
        _c("problem", "string", "the planning problem"),
        _c("plan_id", "string", "the plan, <problem>.<label>"),
        _PARTICIPANT, _VERSION, _PHASE,
        _c("steps", "integer", "actions in the plan", "actions"),
        _c("explicable", "integer", "actions labelled 1", "actions"),
        _c("score", "number", "explicable / steps: the plan's explicability score from this participant",
           "fraction 0-1"),
    )),
    "answers": ("one row per questionnaire answer", (
        _PARTICIPANT, _PHASE, _VERSION,
        _c("question", "string", "question id in questionnaire.toml"),
        _c("answer", "string", "the option value chosen"),
        _c("answered_at", "timestamp", "when the questionnaire was submitted", _TS),
    )),
    "human_models": ("one row per approved human-model version (no phase: it is made from the answers)", (
        _c("version", "integer", "human-model version number"),
        _c("parent", "integer", "the version it followed (empty: the first)"),
        _VERSION,
        _c("sha256", "string", "sha256 of its PDDL text (human-models/human-model-vN.pddl)"),
        _c("threshold", "number", "share an answer needed to be kept", "fraction 0-1"),
        _c("kept", "string", "questions whose winning answer was applied, space-separated"),
        _c("dropped", "string", "questions left out (divided or unanswered), space-separated"),
        _c("winners", "json", "question id -> option value applied"),
        _c("tallies", "json", "question id -> option value -> answers counted"),
        _c("answers_counted", "integer", "answers aggregated", "answers"),
        _c("participants_counted", "integer", "participants whose answers were aggregated", "participants"),
        _c("approved_by", "string", "who approved it (account email, or cli:USER)"),
        _c("approved_at", "timestamp", "when", _TS),
    )),
}
PROLIFIC_COLUMNS = (
    _c("prolific_pid", "string", "Prolific participant id (exported only when asked for: it identifies a person)"),
    _c("prolific_study_id", "string", "Prolific study id"),
    _c("prolific_session_id", "string", "Prolific session id"),
)


@dataclass(frozen=True)
class ExportOptions:
    phase: str | None = None            # only this phase's participants
    version: int | None = None          # only participants of this study version
    prolific_ids: bool = False
    include_unsubmitted: bool = False   # labels of plans not submitted too


@dataclass(frozen=True)
class ExportBundle:
    """The files of one export, by name, and their manifest (itself one of the files)."""

    slug: str
    files: dict[str, bytes]
    rows: dict[str, int] = field(default_factory=dict)

    def write_directory(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in self.files.items():
            path = folder / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)

    def zip_bytes(self) -> bytes:
        """A zip with fixed entry times and order: the same files make the same zip."""
        out = io.BytesIO()
        with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as archive:
            for name in sorted(self.files):
                info = zipfile.ZipInfo(f"{self.slug}-export/{name}", date_time=(1980, 1, 1, 0, 0, 0))
                info.external_attr = 0o644 << 16
                info.compress_type = zipfile.ZIP_DEFLATED
                archive.writestr(info, self.files[name])
        return out.getvalue()


def _text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, datetime):
        return value.isoformat()
    if isinstance(value, dict | list):
        return json.dumps(value, sort_keys=True, separators=(",", ":"))
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _json_value(value: Any) -> Any:
    return value.isoformat() if isinstance(value, datetime) else value


def _csv(columns: tuple[Column, ...], rows: list[dict[str, Any]]) -> bytes:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([c.name for c in columns])
    for row in rows:
        writer.writerow([_text(row[c.name]) for c in columns])
    return out.getvalue().encode()


def _jsonl(columns: tuple[Column, ...], rows: list[dict[str, Any]]) -> bytes:
    lines = [json.dumps({c.name: _json_value(row[c.name]) for c in columns}, ensure_ascii=False, sort_keys=False)
             for row in rows]
    return ("".join(line + "\n" for line in lines)).encode()


def software_version() -> str:
    try:
        return metadata.version("explicable")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "unknown"


def build_export(session: Session, *, slug: str, options: ExportOptions, now: datetime) -> ExportBundle:
    """Every table of the study under `options` (see the module docstring)."""
    if options.phase is not None and options.phase not in PHASES:
        raise InvalidInput(f"The phase must be train or test, not {options.phase!r}.")
    study = session.scalar(select(Study).where(Study.slug == slug))
    if study is None:
        raise NotFound(f"There is no study called {slug!r}.")
    versions = dict(session.execute(select(StudyVersion.id, StudyVersion.number)
                                    .where(StudyVersion.study_id == study.id)).all())
    if options.version is not None and options.version not in versions.values():
        raise NotFound(f"Study {slug!r} has no version {options.version} (it has "
                       f"{', '.join(str(v) for v in sorted(versions.values()))}).")
    people = [p for p in session.scalars(select(Participant).where(Participant.study_id == study.id)
                                         .order_by(Participant.id))
              if (options.phase is None or p.phase == options.phase)
              and (options.version is None or versions[p.study_version_id] == options.version)]
    ids = {p.id: p for p in people}
    tables = {
        "participants": _participants(session, people, versions, options),
        "assignments": _assignments(session, ids, versions),
        "labels": _labels(session, ids, versions, options),
        "scores": _scores(session, ids, versions),
        "answers": _answers(session, ids, versions),
        "human_models": _human_models(session, study, versions),
    }
    files: dict[str, bytes] = {}
    rows: dict[str, int] = {}
    for name, table_rows in tables.items():
        columns = _columns(name, options)
        files[f"{name}.csv"] = _csv(columns, table_rows)
        files[f"{name}.jsonl"] = _jsonl(columns, table_rows)
        rows[f"{name}.csv"] = rows[f"{name}.jsonl"] = len(table_rows)
    for row in tables["human_models"]:
        files[f"human-models/human-model-v{row['version']}.pddl"] = row["_pddl"].encode()
        rows[f"human-models/human-model-v{row['version']}.pddl"] = row["_pddl"].count("\n")
    files["codebook.csv"] = _codebook(options)
    rows["codebook.csv"] = files["codebook.csv"].count(b"\n") - 1
    latest = max(versions.values()) if versions else None
    manifest = {
        "study": slug,
        "study_version": options.version if options.version is not None else latest,
        "filters": {"phase": options.phase, "study_version": options.version, "prolific_ids": options.prolific_ids,
                    "include_unsubmitted": options.include_unsubmitted},
        "exported_at": now.isoformat(),
        "software": {"name": "explicable", "version": software_version()},
        "files": {name: {"rows": rows[name], "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
                  for name, data in sorted(files.items())},
    }
    files["manifest.json"] = (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode()
    return ExportBundle(slug, files, rows)


def export_zip(session: Session, *, slug: str, options: ExportOptions) -> bytes:
    """The export as one zip, made now."""
    return build_export(session, slug=slug, options=options, now=utcnow()).zip_bytes()


def _columns(name: str, options: ExportOptions) -> tuple[Column, ...]:
    columns = TABLES[name][1]
    return columns + PROLIFIC_COLUMNS if name == "participants" and options.prolific_ids else columns


def _codebook(options: ExportOptions) -> bytes:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["file", "column", "type", "unit", "description"])
    for name, (what, _columns_) in TABLES.items():
        for column in _columns(name, options):
            for suffix in (".csv", ".jsonl"):
                writer.writerow([name + suffix, column.name, column.type, column.unit, column.meaning])
        del what
    writer.writerow(["human-models/human-model-vN.pddl", "", "pddl", "", "the PDDL domain of human-model version N"])
    writer.writerow(["manifest.json", "", "json", "", "study, filters, export time, software version, and per "
                     "file its rows, bytes and sha256"])
    return out.getvalue().encode()


def _participants(session: Session, people: list[Participant], versions: dict[int, int],
                  options: ExportOptions) -> list[dict[str, Any]]:
    counts: dict[int, list[int]] = {p.id: [0, 0] for p in people}
    if people:
        for participant_id, status in session.execute(select(Assignment.participant_id, Assignment.status)
                                                      .where(Assignment.participant_id.in_(counts))):
            counts[participant_id][0] += 1
            counts[participant_id][1] += status == "completed"
    rows = []
    for p in people:
        row = {"participant": pseudonym(p.id), "phase": p.phase, "study_version": versions[p.study_version_id],
               "stage": p.stage, "consented_at": p.consented_at, "started_at": p.started_at,
               "completed_at": p.completed_at, "plans_assigned": counts[p.id][0], "plans_submitted": counts[p.id][1]}
        if options.prolific_ids:
            row |= {"prolific_pid": p.prolific_pid, "prolific_study_id": p.prolific_study_id,
                    "prolific_session_id": p.prolific_session_id}
        rows.append(row)
    return rows


def _in(ids: dict[int, Participant]) -> Any:
    return Assignment.participant_id.in_(list(ids))


def _assignments(session: Session, ids: dict[int, Participant], versions: dict[int, int]) -> list[dict[str, Any]]:
    if not ids:
        return []
    result = session.execute(
        select(Assignment, Plan.key, Problem.name).join(Plan, Plan.id == Assignment.plan_id)
        .join(Problem, Problem.id == Plan.problem_id).where(_in(ids))
        .order_by(Assignment.participant_id, Assignment.position, Assignment.id))
    return [{"participant": pseudonym(a.participant_id), "phase": ids[a.participant_id].phase,
             "study_version": versions[ids[a.participant_id].study_version_id], "problem": problem,
             "plan_id": key, "position": a.position, "status": a.status, "assigned_at": a.created_at,
             "completed_at": a.completed_at} for a, key, problem in result]


def _labels(session: Session, ids: dict[int, Participant], versions: dict[int, int],
            options: ExportOptions) -> list[dict[str, Any]]:
    if not ids:
        return []
    statuses = ("completed", "active", "lapsed") if options.include_unsubmitted else ("completed",)
    result = session.execute(
        select(Label, Assignment.participant_id, Assignment.status, Plan.key, Problem.name)
        .join(Assignment, Assignment.id == Label.assignment_id).join(Plan, Plan.id == Assignment.plan_id)
        .join(Problem, Problem.id == Plan.problem_id).where(_in(ids), Assignment.status.in_(statuses))
        .order_by(Assignment.participant_id, Assignment.position, Label.step))
    return [{"problem": problem, "plan_id": key, "participant": pseudonym(pid), "step": label.step,
             "action": label.action, "label": label.value,
             "study_version": versions[ids[pid].study_version_id], "phase": ids[pid].phase,
             "assignment_status": status, "shown_at": label.shown_at, "labelled_at": label.labelled_at,
             "updated_at": label.updated_at, "changes": label.changes}
            for label, pid, status, key, problem in result]


def _scores(session: Session, ids: dict[int, Participant], versions: dict[int, int]) -> list[dict[str, Any]]:
    if not ids:
        return []
    result = session.execute(
        select(Assignment.id, Assignment.participant_id, Plan.key, Problem.name, Plan.steps, Label.value)
        .join(Plan, Plan.id == Assignment.plan_id).join(Problem, Problem.id == Plan.problem_id)
        .join(Label, Label.assignment_id == Assignment.id)
        .where(_in(ids), Assignment.status == "completed")
        .order_by(Assignment.participant_id, Assignment.position, Label.step))
    grouped: dict[int, dict[str, Any]] = {}
    for assignment_id, pid, key, problem, steps, value in result:
        row = grouped.setdefault(assignment_id, {
            "problem": problem, "plan_id": key, "participant": pseudonym(pid),
            "study_version": versions[ids[pid].study_version_id], "phase": ids[pid].phase, "steps": len(steps),
            "explicable": 0})
        row["explicable"] += value
    for row in grouped.values():
        row["score"] = row["explicable"] / row["steps"] if row["steps"] else 0.0
    return list(grouped.values())


def _answers(session: Session, ids: dict[int, Participant], versions: dict[int, int]) -> list[dict[str, Any]]:
    if not ids:
        return []
    result = session.scalars(select(QuestionnaireAnswer).where(QuestionnaireAnswer.participant_id.in_(list(ids)))
                             .order_by(QuestionnaireAnswer.participant_id, QuestionnaireAnswer.question_id))
    return [{"participant": pseudonym(a.participant_id), "phase": ids[a.participant_id].phase,
             "study_version": versions[ids[a.participant_id].study_version_id], "question": a.question_id,
             "answer": a.value, "answered_at": a.answered_at} for a in result]


def _human_models(session: Session, study: Study, versions: dict[int, int]) -> list[dict[str, Any]]:
    rows = session.scalars(select(HumanModelVersion).where(HumanModelVersion.study_id == study.id)
                           .order_by(HumanModelVersion.number)).all()
    numbers = {r.id: r.number for r in rows}
    return [{"version": r.number, "parent": numbers.get(r.parent_id) if r.parent_id else None,
             "study_version": versions[r.study_version_id], "sha256": r.sha256, "threshold": r.threshold,
             "kept": " ".join(r.kept), "dropped": " ".join(r.dropped), "winners": r.winners, "tallies": r.tallies,
             "answers_counted": r.answers_counted, "participants_counted": r.participants_counted,
             "approved_by": r.approved_by, "approved_at": r.approved_at, "_pddl": r.pddl} for r in rows]


def reader(columns: Iterable[Column]) -> Callable[[dict[str, str]], dict[str, Any]]:
    """Parse a CSV row of this export back into typed values (for tests and analyses)."""
    types = {c.name: c.type for c in columns}

    def parse(row: dict[str, str]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name, text in row.items():
            kind = types.get(name, "string")
            if text == "" and kind != "string":
                out[name] = None
            elif kind == "integer":
                out[name] = int(text)
            elif kind == "number":
                out[name] = float(text)
            elif kind == "json":
                out[name] = json.loads(text)
            else:
                out[name] = text
        return out

    return parse
