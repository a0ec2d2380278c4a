"""Training data: LABELS.csv (per-action labels) -> FEATURES.csv (one row per plan and participant).

READING.md, "Scores and learning": a participant labels every action of a plan 1 (explicable) or
0; the plan's score from that participant is the fraction labelled 1; one training sample is one
(plan, participant) pair. Its features are (dA, dC, dS) of the plan (run in M_R) against the
distance-minimizing expected plan of the CURRENT M_H (the study's base `human.pddl`, or the
versioned M_H a questionnaire produced), and the row records that M_H's sha256
(`planner.learning.human_model_hash`) so a model trained on it names the M_H it assumes.

LABELS.csv columns: problem, plan_id, participant, step, action, label (extra columns are
ignored). Every (plan, participant) must label every step exactly once, and the action column
must be the plan's step; anything else is an error naming the file and line.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from planner.distances import DEFAULT_VOCABULARY, LinkMode, NoExpectedPlanError, Vocabulary, best_expected, trace
from planner.errors import PlannerError
from planner.grounding import ground_pair
from planner.learning import FEATURES_VERSION, human_model_hash
from planner.pddl.model import Domain
from planner.plans import normalize_step
from planner.study import CandidatePlan, Study

__all__ = [
    "FEATURES_COLUMNS", "LABELS_COLUMNS", "CSVError", "FeatureRow", "FeatureTable", "FeaturesTimeout",
    "LabelRow", "PlanFeatures", "build_features", "parse_features", "parse_labels", "plan_features",
    "plan_scores", "read_features", "read_labels", "write_features", "write_labels",
]

LABELS_COLUMNS = ("problem", "plan_id", "participant", "step", "action", "label")
FEATURES_COLUMNS = ("problem", "plan_id", "participant", "action", "causal_link", "state_sequence",
                    "composite", "score", "labels", "expected_index", "expected_plans",
                    "expected_complete", "expected_plan", "human_model_hash", "features_version")
#: What `explicable train` needs; the other FEATURES.csv columns are provenance.
TRAIN_COLUMNS = ("problem", "action", "causal_link", "state_sequence", "score")


class CSVError(PlannerError):
    """A fault in a data file, located by file and line (1-based, the header is line 1)."""

    def __init__(self, message: str, file: str = "<csv>", line: int = 0) -> None:
        super().__init__(message)
        self.message = message
        self.file = file
        self.line = line

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.message}" if self.line else f"{self.file}: {self.message}"


class FeaturesTimeout(PlannerError):
    """Enumerating a problem's expected plans ran out of time."""


@dataclass(frozen=True, slots=True)
class LabelRow:
    problem: str
    plan_id: str
    participant: str
    step: int
    action: str
    label: int
    line: int = 0


@dataclass(frozen=True, slots=True)
class PlanFeatures:
    """A candidate plan's features against E(P_H) of its problem."""

    plan_id: str
    problem: str
    action: float
    causal_link: float
    state_sequence: float
    expected_plan: tuple[str, ...]
    expected_index: int
    expected_plans: int
    expected_complete: bool

    @property
    def composite(self) -> float:
        return self.action + self.causal_link + self.state_sequence


@dataclass(frozen=True, slots=True)
class FeatureRow:
    """One training sample: a (plan, participant) pair, its features and its score."""

    problem: str
    plan_id: str
    participant: str
    action: float
    causal_link: float
    state_sequence: float
    score: float
    labels: int
    expected_index: int
    expected_plans: int
    expected_complete: bool
    expected_plan: tuple[str, ...]
    human_model_hash: str | None
    features_version: int = FEATURES_VERSION

    @property
    def composite(self) -> float:
        return self.action + self.causal_link + self.state_sequence


# ------------------------------------------------------------------------------------- LABELS.csv

def _reader(text: str, source: str, required: Sequence[str]) -> csv.DictReader:
    reader = csv.DictReader(io.StringIO(text, newline=""))
    header = reader.fieldnames
    if not header:
        raise CSVError(f"empty file; expected a header with {', '.join(required)}", source, 1)
    reader.fieldnames = [h.strip().lower() for h in header]
    missing = [c for c in required if c not in reader.fieldnames]
    if missing:
        raise CSVError(f"missing column(s) {', '.join(missing)}; the header is "
                       f"{','.join(reader.fieldnames)}", source, 1)
    return reader


def _read_text(path: str | Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise CSVError(f"cannot read ({exc.strerror})", str(path)) from None
    except UnicodeDecodeError:
        raise CSVError("not UTF-8 text", str(path)) from None


def parse_labels(text: str, source: str = "LABELS.csv") -> list[LabelRow]:
    """Rows of a LABELS.csv text, each checked on its own (see `plan_scores` for the rest)."""
    rows: list[LabelRow] = []
    reader = _reader(text, source, LABELS_COLUMNS)
    for record in reader:
        line = reader.line_num
        values = {c: (record.get(c) or "").strip() for c in LABELS_COLUMNS}
        empty = [c for c in LABELS_COLUMNS if not values[c]]
        if empty:
            raise CSVError(f"empty {', '.join(empty)}", source, line)
        try:
            step = int(values["step"])
        except ValueError:
            raise CSVError(f"step must be a whole number, got '{values['step']}'", source, line) from None
        if step < 1:
            raise CSVError(f"step counts from 1, got {step}", source, line)
        if values["label"] not in ("0", "1"):
            raise CSVError(f"label must be 1 (explicable) or 0 (inexplicable), got '{values['label']}'",
                           source, line)
        rows.append(LabelRow(values["problem"], values["plan_id"], values["participant"], step,
                             normalize_step(values["action"]), int(values["label"]), line))
    return rows


def read_labels(path: str | Path) -> list[LabelRow]:
    return parse_labels(_read_text(path), str(path))


def write_labels(rows: Iterable[LabelRow], path: str | Path | None = None) -> str:
    """LABELS.csv text of `rows` (written to `path` when given)."""
    out = io.StringIO(newline="")
    w = csv.writer(out, lineterminator="\n")
    w.writerow(LABELS_COLUMNS)
    for r in rows:
        w.writerow([r.problem, r.plan_id, r.participant, r.step, r.action, r.label])
    return _maybe_write(out.getvalue(), path)


def _maybe_write(text: str, path: str | Path | None) -> str:
    if path is not None:
        target = Path(path)
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = target.with_name(f".{target.name}.tmp")
            tmp.write_text(text, encoding="utf-8", newline="")
            tmp.replace(target)
        except OSError as exc:
            raise CSVError(f"cannot write ({exc.strerror})", str(path)) from None
    return text


def plan_scores(labels: Sequence[LabelRow], plans: Sequence[CandidatePlan],
                source: str = "LABELS.csv") -> dict[tuple[str, str], tuple[float, int]]:
    """Score of each (plan_id, participant): the fraction of its steps labelled 1, and the step count.

    Checks every row against the study's plans: known plan of that problem, the step's action,
    each step labelled once, and every step of the plan labelled.
    """
    by_id = {p.id: p for p in plans}
    seen: dict[tuple[str, str, int], int] = {}
    steps: dict[tuple[str, str], dict[int, int]] = {}
    for r in labels:
        plan = by_id.get(r.plan_id)
        if plan is None:
            raise CSVError(f"plan '{r.plan_id}' is not one of the study's plans", source, r.line)
        if r.problem != plan.problem:
            raise CSVError(f"plan '{r.plan_id}' belongs to problem '{plan.problem}', not '{r.problem}'",
                           source, r.line)
        if r.step > len(plan.steps):
            raise CSVError(f"plan '{r.plan_id}' has {len(plan.steps)} step(s), no step {r.step}", source,
                           r.line)
        if r.action != plan.steps[r.step - 1]:
            raise CSVError(f"step {r.step} of plan '{r.plan_id}' is '{plan.steps[r.step - 1]}', not "
                           f"'{r.action}'", source, r.line)
        key = (r.plan_id, r.participant, r.step)
        if key in seen:
            raise CSVError(f"participant '{r.participant}' labels step {r.step} of '{r.plan_id}' twice "
                           f"(also line {seen[key]})", source, r.line)
        seen[key] = r.line
        steps.setdefault((r.plan_id, r.participant), {})[r.step] = r.label
    out: dict[tuple[str, str], tuple[float, int]] = {}
    for (plan_id, participant), labelled in steps.items():
        n = len(by_id[plan_id].steps)
        if len(labelled) != n:
            missing = sorted(set(range(1, n + 1)) - set(labelled))
            raise CSVError(f"participant '{participant}' labelled {len(labelled)} of the {n} steps of "
                           f"'{plan_id}' (missing step(s) {', '.join(map(str, missing))}): a score needs "
                           "every step", source)
        out[(plan_id, participant)] = (sum(labelled.values()) / n, n)
    return out


# ------------------------------------------------------------------------------------- features

def plan_features(study: Study, plan_ids: Iterable[str] | None = None, *, human: Domain | None = None,
                  limit: int = 1000, time_limit: float | None = None,
                  links: LinkMode = LinkMode.NGUYEN,
                  vocabulary: Vocabulary = DEFAULT_VOCABULARY,
                  unsolvable: Literal["error", "skip"] = "error") -> dict[str, PlanFeatures]:
    """Features of the study's candidate plans (all, or `plan_ids`) against E(P_H) of the M_H
    `human` (default the study's own). E(P_H) is enumerated once per problem.

    Raises `NoExpectedPlanError` when M_H cannot solve a problem (with `unsolvable="skip"`, a
    problem M_H is proved unable to solve is left out instead: people holding that M_H expect no
    plan at all, so no distance is defined), `FeaturesTimeout` when `time_limit` (seconds, per
    problem) runs out before any expected plan is found.
    """
    from planner.search import all_optimal_plans

    human_domain = study.human if human is None else human
    # The study's mapping serves every M_H version; only entries naming a schema this M_H has
    # apply (before an answer adds `waitatstopsign`, the robot's names must stay as they are).
    mapping = study.mapping.for_human(human_domain)
    wanted = None if plan_ids is None else set(plan_ids)
    problems = {p.name: p for p in study.problems}
    by_problem: dict[str, list[CandidatePlan]] = {}
    for plan in study.plans:
        if wanted is None or plan.id in wanted:
            by_problem.setdefault(plan.problem, []).append(plan)
    out: dict[str, PlanFeatures] = {}
    for name in sorted(by_problem):
        robot_task, human_task = ground_pair(study.robot, human_domain, problems[name].problem)
        expected = all_optimal_plans(human_task, limit=limit, time_limit=time_limit)
        if not expected.plans:
            if expected.status == "timeout":
                raise FeaturesTimeout(f"problem '{name}': out of time enumerating the expected plans")
            if expected.status == "unsolvable" and unsolvable == "skip":
                continue
            found = "proved unsolvable" if expected.status == "unsolvable" else \
                f"search stopped: {expected.status}, {expected.stopped_by or 'no budget'}"
            raise NoExpectedPlanError(f"problem '{name}': M_H '{human_domain.name}' has no plan ({found} after "
                                      f"{expected.nodes} nodes), so no expected plan to compute features "
                                      "against")
        mask = robot_task.fluent_mask | human_task.fluent_mask
        for plan in by_problem[name]:
            robot = trace(robot_task, plan.steps, mapping.canonical_robot, fluent_mask=mask,
                          links=links, vocabulary=vocabulary, source=str(plan.path))
            f = best_expected(robot, human_task, expected.plans, mapping, mask, links=links,
                              vocabulary=vocabulary)
            d = f.distances
            out[plan.id] = PlanFeatures(plan.id, name, d.action, d.causal_link, d.state_sequence,
                                        f.expected_plan, f.expected_index, f.expected_count,
                                        expected.complete)
    return out


def build_features(study: Study, labels: Sequence[LabelRow], *, human: Domain | None = None,
                   human_text: str | None = None, limit: int = 1000, time_limit: float | None = None,
                   source: str = "LABELS.csv", unsolvable: Literal["error", "skip"] = "error") -> list[FeatureRow]:
    """One FeatureRow per (plan, participant) of `labels`, sorted by problem, plan, participant.

    `human`/`human_text` are the current M_H and its PDDL text (default: the study's base M_H);
    give both or neither, since the text is what the rows' `human_model_hash` names.
    `unsolvable="skip"` leaves out the labels of problems M_H cannot solve (see `plan_features`).
    """
    if (human is None) != (human_text is None):
        raise ValueError("give both the M_H domain and its text, or neither")
    text = study.human_text if human_text is None else human_text
    scores = plan_scores(labels, study.plans, source)
    per_plan = plan_features(study, {plan_id for plan_id, _ in scores}, human=human, limit=limit,
                             time_limit=time_limit, unsolvable=unsolvable)
    digest = human_model_hash(text)
    rows = []
    for (plan_id, participant), (score, n) in scores.items():
        f = per_plan.get(plan_id)
        if f is None:  # its problem was skipped: M_H has no plan for it
            continue
        rows.append(FeatureRow(f.problem, plan_id, participant, f.action, f.causal_link, f.state_sequence,
                               score, n, f.expected_index, f.expected_plans, f.expected_complete,
                               f.expected_plan, digest))
    rows.sort(key=lambda r: (r.problem, r.plan_id, r.participant))
    return rows


# ------------------------------------------------------------------------------------- FEATURES.csv

def write_features(rows: Iterable[FeatureRow], path: str | Path | None = None) -> str:
    """FEATURES.csv text (floats in shortest round-trip form, so re-reading is exact)."""
    out = io.StringIO(newline="")
    w = csv.writer(out, lineterminator="\n")
    w.writerow(FEATURES_COLUMNS)
    for r in rows:
        w.writerow([r.problem, r.plan_id, r.participant, repr(r.action), repr(r.causal_link),
                    repr(r.state_sequence), repr(r.composite), repr(r.score), r.labels, r.expected_index,
                    r.expected_plans, "true" if r.expected_complete else "false",
                    " ; ".join(r.expected_plan), r.human_model_hash or "", r.features_version])
    return _maybe_write(out.getvalue(), path)


@dataclass(frozen=True)
class FeatureTable:
    """What `train` needs from a FEATURES.csv: X (action, causal_link, state_sequence), y, groups,
    and the provenance columns' single values (None when the file does not carry them)."""

    X: tuple[tuple[float, float, float], ...]
    y: tuple[float, ...]
    groups: tuple[str, ...]
    human_model_hash: str | None
    features_version: int
    source: str


def _float(value: str, column: str, source: str, line: int) -> float:
    try:
        x = float(value)
    except ValueError:
        raise CSVError(f"{column} must be a number, got '{value}'", source, line) from None
    if not math.isfinite(x):
        raise CSVError(f"{column} must be finite, got '{value}'", source, line)
    return x


def parse_features(text: str, source: str = "FEATURES.csv") -> FeatureTable:
    """Read the training columns of a FEATURES.csv text; provenance columns must be uniform.

    A file without `human_model_hash` (or with it empty) names no M_H; a file without
    `features_version` is taken to be of the current version (a hand-made table).
    """
    reader = _reader(text, source, TRAIN_COLUMNS)
    X, y, groups = [], [], []
    hashes: dict[str, int] = {}
    versions: dict[str, int] = {}
    for record in reader:
        line = reader.line_num
        problem = (record.get("problem") or "").strip()
        if not problem:
            raise CSVError("empty problem", source, line)
        X.append(tuple(_float((record.get(c) or "").strip(), c, source, line)
                       for c in ("action", "causal_link", "state_sequence")))
        y.append(_float((record.get("score") or "").strip(), "score", source, line))
        groups.append(problem)
        hashes.setdefault((record.get("human_model_hash") or "").strip(), line)
        versions.setdefault((record.get("features_version") or "").strip(), line)
    if not X:
        raise CSVError("no rows", source, 1)
    if len(hashes) > 1:
        first, second = sorted(hashes.items(), key=lambda kv: kv[1])[:2]
        raise CSVError(f"rows computed against different M_H (human_model_hash '{first[0]}' on line "
                       f"{first[1]}, '{second[0]}' here): train on one M_H at a time", source, second[1])
    if len(versions) > 1:
        line = sorted(versions.values())[1]
        raise CSVError("rows of different features_version", source, line)
    (digest,) = hashes
    (version_text,) = versions
    try:
        version = int(version_text) if version_text else FEATURES_VERSION
    except ValueError:
        raise CSVError(f"features_version must be a whole number, got '{version_text}'", source,
                       versions[version_text]) from None
    return FeatureTable(tuple(X), tuple(y), tuple(groups), digest or None, version, source)


def read_features(path: str | Path) -> FeatureTable:
    return parse_features(_read_text(path), str(path))
