"""Whether a study takes new participants now, and if not, why: one answer for the landing page,
the study link, the consent form and the researchers' dashboard.

A study is offered when it is open, has content, its current phase has plans, and enough of them
have a free slot for a newcomer to get a full set (`assignment.start_labelling` gives nobody
fewer plans than the others). Otherwise a newcomer would consent only to read "no places left";
instead the study is not listed, its link says honestly why, and the dashboard shows
`not_offered_reason`, written for the researcher who can change it.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Literal

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import Study, StudyVersion
from app.services.assignment import plans_with_free_slots
from app.services.phase import PhaseView, phase_view

NotOffered = Literal["closed", "no_content", "no_plans", "full"]

# What a visitor who opens the link of a study that is not offered reads: (title, message).
VISITOR_PAGES: dict[NotOffered, tuple[str, str]] = {
    "closed": ("This study is closed",
               "This study no longer accepts new participants. Thank you for your interest."),
    "no_content": ("This study is not ready yet",
                   "This study has nothing to show yet. Please try again later; nothing was recorded about you."),
    "no_plans": ("Nothing to label right now",
                 "This study is between two phases and has no plans for new participants yet. Please try "
                 "again later; nothing was recorded about you. If you came from Prolific, please return the "
                 "study there."),
    "full": ("No places left",
             "Every plan of this study already has all the participants it needs, so there is nothing left "
             "to label. Nothing was recorded about you. If you came from Prolific, please return the study "
             "there. Thank you!"),
}


@dataclass(frozen=True)
class StudyOffer:
    slug: str
    name: str
    description: str
    is_open: bool
    version: int | None             # the version newcomers would get
    phase: PhaseView | None         # the current phase of that version
    free_plans: int                 # plans of the phase with a free slot now
    offered: bool
    not_offered: NotOffered | None
    not_offered_reason: str | None  # for researchers: what stops it, and what would change that

    @property
    def visitor_title(self) -> str:
        return VISITOR_PAGES[self.not_offered][0] if self.not_offered else ""

    @property
    def visitor_message(self) -> str:
        return VISITOR_PAGES[self.not_offered][1] if self.not_offered else ""


def latest_version(session: Session, study_id: int) -> StudyVersion | None:
    return session.scalar(
        select(StudyVersion).where(StudyVersion.study_id == study_id).order_by(StudyVersion.number.desc()).limit(1)
    )


def study_offer(session: Session, *, study: Study, now: datetime) -> StudyOffer:
    """Whether `study` takes new participants at `now`; see the module docstring."""
    version = latest_version(session, study.id)
    name = version.name if version is not None else study.slug
    description = version.description if version is not None else ""
    if version is None:
        return _offer(study, name, description, None, None, 0, "no_content",
                      "No study package was imported yet: run `explicable study import` with its folder.")
    phase = phase_view(session, version=version, phase=study.current_phase)
    free = plans_with_free_slots(session, study_version_id=version.id, phase=phase.name, now=now)
    if not study.is_open:
        return _offer(study, name, description, version, phase, free, "closed",
                      "The study is closed to new participants; open it to offer it again.")
    if phase.plans == 0:
        return _offer(study, name, description, version, phase, free, "no_plans",
                      f"The {phase.label} phase has no plans in version {version.number}, so newcomers would "
                      f"have nothing to label: add plans for its {phase.name} problems and import the study "
                      "again, or switch the study to the other phase.")
    if free < phase.plans_to_label:
        return _offer(study, name, description, version, phase, free, "full",
                      f"Every place of the {phase.label} phase is taken: {free} of its {phase.plans} plans "
                      f"have a free slot, and a participant needs {phase.plans_to_label}. Places held by "
                      f"participants who stop part-way free up {phase.settings.lease_minutes} minutes after "
                      "their last visit.")
    return _offer(study, name, description, version, phase, free, None, None)


def offered_studies(session: Session, *, now: datetime) -> list[StudyOffer]:
    """The studies a newcomer can take part in now, by slug (the landing page's list)."""
    offers = (study_offer(session, study=study, now=now)
              for study in session.scalars(select(Study).where(Study.is_open.is_(True)).order_by(Study.slug)))
    return [offer for offer in offers if offer.offered]


def _offer(study: Study, name: str, description: str, version: StudyVersion | None, phase: PhaseView | None,
           free: int, not_offered: NotOffered | None, reason: str | None) -> StudyOffer:
    return StudyOffer(slug=study.slug, name=name, description=description, is_open=study.is_open,
                      version=version.number if version is not None else None, phase=phase,
                      free_plans=free, offered=not_offered is None, not_offered=not_offered,
                      not_offered_reason=reason)
