"""What a phase asks of its participants: how many plans they label, whether a questionnaire
follows, and the consent and instructions they read. The consent page, the instructions, the
flow and the researchers' dashboard all read it here, so no page promises what the phase lacks
(the test phase has no questionnaire; a phase can have fewer plans than `plans_per_participant`).
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import Plan, StudyVersion
from planner.study import PhaseSettings, phase_settings


@dataclass(frozen=True)
class PhaseView:
    """One phase of one study version, as a participant of that phase meets it."""

    name: str                   # "train" or "test"
    settings: PhaseSettings     # [settings] with [settings.<phase>] over it
    plans: int                  # plans the phase has in this version
    plans_to_label: int         # what one participant labels: every one of them gets as many
    questions: int              # questionnaire questions after the plans (0: none)
    consent: str
    instructions: str

    @property
    def label(self) -> str:
        return "training" if self.name == "train" else "test"


def questions_in_phase(version: StudyVersion, phase: str) -> int:
    """The questionnaire belongs to the training phase: it asks about the model that the test
    phase's plans are then generated with."""
    return len(version.questionnaire) if phase == "train" else 0


def phase_text(version: StudyVersion, key: str, phase: str) -> str:
    """The phase's own consent or instructions text ([test] in study.toml), else the study-wide one."""
    own = (version.phase_texts or {}).get(phase) or {}
    return str(own.get(key) or getattr(version, key))


def phase_view(session: Session, *, version: StudyVersion, phase: str) -> PhaseView:
    settings = phase_settings(version.settings, phase)
    plans = session.scalar(
        select(func.count()).select_from(Plan).where(Plan.study_version_id == version.id, Plan.phase == phase)
    ) or 0
    return PhaseView(
        name=phase, settings=settings, plans=plans,
        plans_to_label=min(settings.plans_per_participant, plans),
        questions=questions_in_phase(version, phase),
        consent=phase_text(version, "consent", phase),
        instructions=phase_text(version, "instructions", phase),
    )
