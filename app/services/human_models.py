"""From the questionnaire answers in the database to an approved, versioned M_H.

`propose` tallies the answers participants gave (not the package's published `reference_tally`),
decides every question at the study's threshold (`planner.aggregate`), applies the kept answers'
edits to the base M_H of the study's latest version, and diffs the result against that base and
against the current approved version (`planner.domain_diff`). `approve` stores the proposal as
the next *human-model version*, with its provenance; versions are only ever added (the model
refuses updates and deletes), and everything downstream names a version by its number.

Only answers given to the same questionnaire as the latest study version's are counted: a
participant of an older version whose questionnaire differed answered other questions (they are
reported as excluded, never silently mixed in).
"""

from __future__ import annotations

import hashlib
import tomllib
from dataclasses import dataclass
from datetime import datetime
from functools import lru_cache
from fractions import Fraction
from pathlib import Path

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.db import run_write
from app.errors import Conflict, InvalidInput, NotFound
from app.models import HumanModelVersion, Participant, QuestionnaireAnswer, Study, StudyVersion, utcnow
from app.services.accounts import UserView
from planner.aggregate import aggregate, tally, winning_edits
from planner.domain_diff import DomainDiff, diff_domains
from planner.edits import apply_edits
from planner.errors import StudyError
from planner.pddl import parse_domain
from planner.pddl.model import Domain
from planner.pddl.printer import print_domain
from planner.questionnaire import Question, parse_questionnaire


@dataclass(frozen=True)
class OptionTally:
    value: str
    label: str
    count: int
    share: float                # of the question's answers (0 without answers)
    wins: bool                  # this option's edits are applied


@dataclass(frozen=True)
class QuestionTally:
    """One row group of the paper's Table 1: the question, each option's count and share, and
    whether the leading answer reaches the threshold."""

    id: str
    text: str
    options: tuple[OptionTally, ...]
    total: int
    kept: bool
    winner: str | None


@dataclass(frozen=True)
class Proposal:
    slug: str
    study_version: int
    threshold: float
    questions: tuple[QuestionTally, ...]
    kept: tuple[str, ...]
    dropped: tuple[str, ...]
    winners: dict[str, str]
    edits: tuple[str, ...]              # one line per applied edit
    answers_counted: int
    participants_counted: int
    participants_excluded: int          # answered another version's questionnaire
    pddl: str
    sha256: str
    diff_base: DomainDiff
    current_version: int | None         # the latest approved version, if any
    diff_current: DomainDiff | None     # against it (None when there is none)

    @property
    def same_as_current(self) -> bool:
        return self.diff_current is not None and self.diff_current.identical


@dataclass(frozen=True)
class HumanVersionView:
    number: int
    parent: int | None
    study_version: int
    sha256: str
    threshold: float
    kept: tuple[str, ...]
    dropped: tuple[str, ...]
    winners: dict[str, str]
    tallies: dict[str, dict[str, int]]
    answers_counted: int
    participants_counted: int
    approved_by: str
    approved_at: datetime
    pddl: str


def _study(session: Session, slug: str) -> Study:
    study = session.scalar(select(Study).where(Study.slug == slug))
    if study is None:
        raise NotFound(f"There is no study called {slug!r}.")
    return study


def _latest_version(session: Session, study: Study) -> StudyVersion:
    version = session.scalar(select(StudyVersion).where(StudyVersion.study_id == study.id)
                             .order_by(StudyVersion.number.desc()).limit(1))
    if version is None:
        raise NotFound(f"Study {study.slug!r} has no imported version.")
    return version


def _latest_human(session: Session, study: Study) -> HumanModelVersion | None:
    return session.scalar(select(HumanModelVersion).where(HumanModelVersion.study_id == study.id)
                          .order_by(HumanModelVersion.number.desc()).limit(1))


@lru_cache(maxsize=32)
def _parsed(human_text: str, questionnaire_text: str, where: str) -> tuple[Domain, tuple[Question, ...]]:
    """Base M_H and questions of a stored package (cached: the dashboard polls)."""
    human = parse_domain(human_text, f"{where} human.pddl")
    source = Path(f"{where} questionnaire.toml")
    try:
        data = tomllib.loads(questionnaire_text)
    except tomllib.TOMLDecodeError as error:
        raise StudyError(f"{source}: {error}") from None
    return human, parse_questionnaire(data, source, human).questions


def parsed_package(version: StudyVersion) -> tuple[Domain, tuple[Question, ...]]:
    return _parsed(version.human_text, version.questionnaire_text, f"{version.study.slug} v{version.number}")


def answer_tallies(session: Session, study: Study, version: StudyVersion) -> tuple[
        tuple[QuestionTally, ...], int, int]:
    """Table 1 from the stored answers: per question and option the count, the share and the
    verdict at the study's threshold; with the participants counted and excluded."""
    _human, questions = parsed_package(version)
    responses, excluded = collected_answers(session, study, version)
    counts = {qid: dict(c) for qid, c in tally(questions, _known(questions, responses)).items()}
    winners = aggregate(questions, counts, version.threshold).winners()
    return _question_tallies(questions, counts, winners), len(responses), excluded


def collected_answers(session: Session, study: Study, version: StudyVersion) -> tuple[list[dict[str, str]], int]:
    """Each counted participant's answers (question id -> option value), and how many
    participants were left out because they answered a different questionnaire."""
    rows = session.execute(
        select(Participant.id, StudyVersion.questionnaire_text, QuestionnaireAnswer.question_id,
               QuestionnaireAnswer.value)
        .join(QuestionnaireAnswer, QuestionnaireAnswer.participant_id == Participant.id)
        .join(StudyVersion, StudyVersion.id == Participant.study_version_id)
        .where(Participant.study_id == study.id)
        .order_by(Participant.id, QuestionnaireAnswer.question_id)
    ).all()
    responses: dict[int, dict[str, str]] = {}
    excluded: set[int] = set()
    for participant_id, questionnaire_text, question, value in rows:
        if questionnaire_text != version.questionnaire_text:
            excluded.add(participant_id)
            continue
        responses.setdefault(participant_id, {})[question] = value
    return list(responses.values()), len(excluded)


def _known(questions: tuple[Question, ...], responses: list[dict[str, str]]) -> list[dict[str, str]]:
    """The answers to questions and options the questionnaire has (the flow accepts no others;
    rows written by hand or by another tool are left out rather than failing the page)."""
    options = {q.id: {o.value for o in q.options} for q in questions}
    return [{k: v for k, v in r.items() if v in options.get(k, ())} for r in responses]


def _question_tallies(questions: tuple[Question, ...], counts: dict[str, dict[str, int]],
                      winners: dict[str, str]) -> tuple[QuestionTally, ...]:
    out = []
    for q in questions:
        total = sum(counts.get(q.id, {}).values())
        options = tuple(OptionTally(o.value, o.label, counts.get(q.id, {}).get(o.value, 0),
                                    float(Fraction(counts.get(q.id, {}).get(o.value, 0), total)) if total else 0.0,
                                    winners.get(q.id) == o.value) for o in q.options)
        out.append(QuestionTally(q.id, q.text, options, total, q.id in winners, winners.get(q.id)))
    return tuple(out)


def propose(session: Session, *, slug: str) -> Proposal:
    """The M_H the collected answers imply now (see the module docstring)."""
    study = _study(session, slug)
    version = _latest_version(session, study)
    human, questions = parsed_package(version)
    responses, excluded = collected_answers(session, study, version)
    counts = {qid: dict(c) for qid, c in tally(questions, _known(questions, responses)).items()}
    result = aggregate(questions, counts, version.threshold)
    edits = winning_edits(questions, result)
    domain = apply_edits(human, edits)
    text = print_domain(domain)
    label = f"study version {version.number} human.pddl"
    diff_base = diff_domains(human, domain, old_label=f"a/base ({label})", new_label="b/proposed M_H")
    current = _latest_human(session, study)
    diff_current = None
    if current is not None:
        current_domain = parse_domain(current.pddl, f"{slug} human-model version {current.number}")
        diff_current = diff_domains(current_domain, domain, old_label=f"a/human-model version {current.number}",
                                    new_label="b/proposed M_H")
    winners = result.winners()
    return Proposal(
        slug=slug, study_version=version.number, threshold=version.threshold,
        questions=_question_tallies(questions, counts, winners), kept=result.kept(), dropped=result.dropped(),
        winners=winners, edits=tuple(e.describe() for e in edits),
        answers_counted=sum(len(r) for r in responses), participants_counted=len(responses),
        participants_excluded=excluded, pddl=text, sha256=hashlib.sha256(text.encode()).hexdigest(),
        diff_base=diff_base, current_version=current.number if current else None, diff_current=diff_current,
    )


def approve(session: Session, *, slug: str, reviewed_sha256: str | None, approver: UserView | None,
            approver_name: str, now: datetime) -> HumanVersionView:
    """Store the current proposal as the next version (inside the caller's write transaction).

    `reviewed_sha256` is the hash of the M_H the approver looked at: when answers arrived since
    and the proposal changed, the approval is refused rather than storing an unseen model.
    """
    proposal = propose(session, slug=slug)
    if proposal.participants_counted == 0:
        raise InvalidInput("No questionnaire answers are stored yet: there is nothing to aggregate.")
    if reviewed_sha256 is not None and reviewed_sha256 != proposal.sha256:
        raise Conflict("The answers changed since this page was loaded, and with them the proposed M_H. "
                       "Review it again before approving.")
    study = _study(session, slug)
    version = _latest_version(session, study)
    parent = _latest_human(session, study)
    if parent is not None and parent.sha256 == proposal.sha256:
        raise Conflict(f"The proposed M_H is identical to human-model version {parent.number}; nothing to approve.")
    row = HumanModelVersion(
        study_id=study.id, number=(parent.number + 1) if parent else 1, parent_id=parent.id if parent else None,
        study_version_id=version.id, pddl=proposal.pddl, sha256=proposal.sha256, threshold=proposal.threshold,
        kept=list(proposal.kept), dropped=list(proposal.dropped), winners=dict(proposal.winners),
        tallies={q.id: {o.value: o.count for o in q.options} for q in proposal.questions},
        answers_counted=proposal.answers_counted, participants_counted=proposal.participants_counted,
        approved_by_id=approver.id if approver else None, approved_by=approver_name, approved_at=now,
    )
    session.add(row)
    session.flush()
    return _version_view(row, parent.number if parent else None, version.number)


def _version_view(row: HumanModelVersion, parent: int | None, study_version: int) -> HumanVersionView:
    return HumanVersionView(
        number=row.number, parent=parent, study_version=study_version, sha256=row.sha256,
        threshold=row.threshold, kept=tuple(row.kept), dropped=tuple(row.dropped), winners=dict(row.winners),
        tallies={k: dict(v) for k, v in row.tallies.items()}, answers_counted=row.answers_counted,
        participants_counted=row.participants_counted, approved_by=row.approved_by, approved_at=row.approved_at,
        pddl=row.pddl,
    )


def list_versions(session: Session, *, slug: str) -> list[HumanVersionView]:
    """Every approved version of a study, oldest first."""
    study = _study(session, slug)
    rows = session.scalars(select(HumanModelVersion).where(HumanModelVersion.study_id == study.id)
                           .order_by(HumanModelVersion.number)).all()
    numbers = {r.id: r.number for r in rows}
    study_versions = dict(session.execute(select(StudyVersion.id, StudyVersion.number)
                                          .where(StudyVersion.study_id == study.id)).all())
    return [_version_view(r, numbers.get(r.parent_id) if r.parent_id else None, study_versions[r.study_version_id])
            for r in rows]


def review(session: Session, *, slug: str) -> tuple[Proposal, list[HumanVersionView]]:
    """What the review page shows: the proposal and every approved version (one session)."""
    return propose(session, slug=slug), list_versions(session, slug=slug)


def get_version(session: Session, *, slug: str, number: int) -> HumanVersionView:
    for view in list_versions(session, slug=slug):
        if view.number == number:
            return view
    raise NotFound(f"Study {slug!r} has no human-model version {number}.")


def latest_number(session: Session, *, study_id: int) -> int | None:
    return session.scalar(select(func.max(HumanModelVersion.number)).where(HumanModelVersion.study_id == study_id))


def approve_proposal(session: Session, *, slug: str, reviewed_sha256: str | None, approver: UserView | None,
                     approver_name: str) -> HumanVersionView:
    """`approve` in its own write transaction."""
    now = utcnow()
    return run_write(session, lambda s: approve(s, slug=slug, reviewed_sha256=reviewed_sha256, approver=approver,
                                                approver_name=approver_name, now=now))
