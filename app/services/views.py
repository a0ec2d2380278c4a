"""Typed views the participant services hand to routes and templates (never a model).

Frozen dataclasses of plain values: a template cannot trigger a lazy load after the session
closed, and a route can only show what the service chose to give it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from app.services.phase import PhaseView


@dataclass(frozen=True)
class Redirect:
    """The participant belongs on another page (303 See Other)."""

    url: str


@dataclass(frozen=True)
class StudyView:
    slug: str
    is_open: bool
    phase: str


@dataclass(frozen=True)
class VersionView:
    """The texts and settings of the study version a participant takes part in."""

    name: str
    description: str
    instructions: str
    consent: str
    questionnaire: tuple[Any, ...]
    plans_per_participant: int
    completion_code: str | None = None
    redirect_url: str | None = None


@dataclass(frozen=True)
class ParticipantView:
    """Who is asking. `session_token` is their cookie and what their form tokens are bound to;
    `resume_code` is what they type to continue on another device."""

    id: int
    slug: str
    session_token: str
    stage: str
    phase: str
    resume_code: str | None


@dataclass(frozen=True)
class Progress:
    total: int
    done: int


@dataclass(frozen=True)
class ConsentPage:
    study: StudyView
    version: VersionView
    phase: PhaseView


@dataclass(frozen=True)
class InstructionsPage:
    study: StudyView
    version: VersionView
    participant: ParticipantView
    phase: PhaseView


@dataclass(frozen=True)
class PlanRow:
    """One action of the plan as the labels list shows it."""

    step: int
    action: str
    words: str
    shown: bool
    label: int | None
    added: tuple[str, ...]
    deleted: tuple[str, ...]


@dataclass(frozen=True)
class PlanPage:
    study: StudyView
    version: VersionView
    participant: ParticipantView
    assignment_id: int
    plan_key: str
    rows: tuple[PlanRow, ...]
    renderer: str
    next_unshown: int | None
    progress: Progress
    position: int | None
    focus_step: int | None
    initial_words: tuple[str, ...]
    static_words: tuple[str, ...]
    goal_words: tuple[str, ...]
    player: dict[str, Any] = field(default_factory=dict)

    @property
    def all_labelled(self) -> bool:
        return all(r.label is not None for r in self.rows)


@dataclass(frozen=True)
class QuestionnairePage:
    study: StudyView
    version: VersionView
    participant: ParticipantView
    progress: Progress


@dataclass(frozen=True)
class DonePage:
    study: StudyView
    version: VersionView
    participant: ParticipantView
    code: str | None
    redirect: str | None


@dataclass(frozen=True)
class NoPlacesPage:
    study: StudyView
    version: VersionView
    participant: ParticipantView


@dataclass(frozen=True)
class LabelStored:
    """A label committed: its step and value, and where a plain form goes next."""

    step: int
    value: int
    next_url: str


@dataclass(frozen=True)
class Entered:
    """A participant admitted (consent, resume code): their cookie and their page."""

    slug: str
    session_token: str
    next_url: str
    created: bool = False


@dataclass(frozen=True)
class Declined:
    """Consent declined; nothing stored."""
