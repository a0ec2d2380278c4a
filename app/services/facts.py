"""What never changes once imported, read from the database once per engine: a study version's
settings and texts, a plan's key, steps and the words its page shows.

Study versions and plans are written by the importer and never updated or deleted (new content
is a new version), so a participant's request need not load them again: the plan page otherwise
loaded the plan's animation and the version's texts (kilobytes of JSON and PDDL) and worded every
atom on each visit, and every label re-read the version's settings. The cache belongs to the
engine (a test's fresh database gets a fresh engine, so it never sees another database's rows).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any, TypeVar
from weakref import WeakKeyDictionary

from sqlalchemy import Engine, select
from sqlalchemy.orm import Session

from app.db import engine_of
from app.models import Plan, StudyVersion
from app.services.views import VersionView
from planner.study import SPLITS, PhaseSettings, phase_settings

T = TypeVar("T")

_CACHES: WeakKeyDictionary[Engine, dict[Hashable, Any]] = WeakKeyDictionary()
_GUARD = threading.Lock()


def cached(session: Session, key: Hashable, compute: Callable[[], T]) -> T:
    """`compute()`, once per engine of `session` and `key` (two threads may both compute it the
    first time; both get equal values)."""
    engine = engine_of(session)
    with _GUARD:
        cache = _CACHES.setdefault(engine, {})
        if key in cache:
            return cache[key]  # type: ignore[no-any-return]
    value = compute()
    with _GUARD:
        return cache.setdefault(key, value)  # type: ignore[no-any-return]


#: Per engine, at most this many `remember`ed entries (one per participant and per assignment a
#: process served, a few hundred bytes each); past it the oldest go. A forgotten participant's
#: next step takes the two-statement way, which remembers them again.
MAX_REMEMBERED = 100_000
_REMEMBERED: WeakKeyDictionary[Engine, dict[Hashable, Any]] = WeakKeyDictionary()


def known(engine: Engine, key: Hashable) -> Any | None:
    """What `cached` or `remember` holds for `key` on `engine`, or None: for a caller that has no
    session to load it with (`app.db_direct`); it takes the full way, which loads it."""
    with _GUARD:
        found = _CACHES.get(engine, {}).get(key)
        return found if found is not None else _REMEMBERED.get(engine, {}).get(key)


def remember(engine: Engine, key: Hashable, value: Any) -> None:
    """Keep `value` for `key` on `engine`: something that never changes, read by a caller that
    queried it anyway (`app.services.hot_path`); the oldest entry goes past `MAX_REMEMBERED`."""
    with _GUARD:
        kept = _REMEMBERED.setdefault(engine, {})
        if key not in kept:
            if len(kept) >= MAX_REMEMBERED:
                del kept[next(iter(kept))]  # dicts keep insertion order: the oldest
            kept[key] = value


@dataclass(frozen=True)
class VersionFacts:
    """A study version as the participant's requests use it."""

    id: int
    settings: dict[str, Any]
    questionnaire: tuple[Any, ...]
    view: VersionView
    phrasebook: dict[str, str]
    # Each phase's settings, worked out once: every step's lease check needs its lease length.
    phases: dict[str, PhaseSettings] = field(default_factory=dict)

    def phase(self, name: str) -> PhaseSettings:
        """Phase `name`'s settings (`planner.study.phase_settings`, which refuses an unknown phase)."""
        found = self.phases.get(name)
        return found if found is not None else phase_settings(self.settings, name)


def version_facts(session: Session, version_id: int) -> VersionFacts:
    def load() -> VersionFacts:
        from app.services.participant_pages import version_view
        from app.services.wording import phrasebook_of

        version = session.get(StudyVersion, version_id)
        assert version is not None  # a foreign key
        return VersionFacts(id=version.id, settings=dict(version.settings),
                            questionnaire=tuple(version.questionnaire), view=version_view(version),
                            phrasebook=phrasebook_of(version),
                            phases={name: phase_settings(version.settings, name) for name in SPLITS})

    return cached(session, ("version", version_id), load)


@dataclass(frozen=True)
class PlanFacts:
    """A plan's identity and steps (what every write checks against)."""

    id: int
    key: str
    steps: tuple[str, ...]


def plan_facts(session: Session, plan_id: int) -> PlanFacts:
    def load() -> PlanFacts:
        row = session.execute(select(Plan.key, Plan.steps).where(Plan.id == plan_id)).first()
        assert row is not None  # a foreign key
        return PlanFacts(id=plan_id, key=row[0], steps=tuple(row[1]))

    return cached(session, ("plan", plan_id), load)

