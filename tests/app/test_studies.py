"""`app.services.studies`: finding a study by slug and switching its phase, as the CLI (and the
console to come) call them: inside `run_write`, refusing bad input without changing anything."""

from __future__ import annotations

import pytest
from webtest_support import import_into, tiny_study

from app.config import Settings
from app.db import make_engine, make_session_factory, run_write
from app.errors import InvalidInput, NotFound
from app.services.studies import find_study, set_phase


def test_set_phase_switches_and_refusals_change_nothing(settings: Settings) -> None:
    import_into(settings, tiny_study(slug="tiny"))
    engine = make_engine(settings)
    try:
        with make_session_factory(engine)() as session:
            assert find_study(session, slug="nope") is None
            study = run_write(session, lambda s: set_phase(s, slug="tiny", phase="test"))
            assert study.current_phase == "test"
            with pytest.raises(InvalidInput, match="train or test"):
                run_write(session, lambda s: set_phase(s, slug="tiny", phase="later"))
            with pytest.raises(NotFound):
                run_write(session, lambda s: set_phase(s, slug="nope", phase="train"))
            with pytest.raises(TypeError):
                set_phase(session, "tiny", "train")  # type: ignore[misc]  # keyword-only after the session
        with make_session_factory(engine)() as session:
            found = find_study(session, slug="tiny")
            assert found is not None and found.current_phase == "test"
    finally:
        engine.dispose()
