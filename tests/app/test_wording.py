"""A study's wording is study data: imported from its wording.toml, stored with the version, used
by the plan page; versions imported before revision 0002 keep the phrasebook they were shown with."""

from __future__ import annotations

import dataclasses
import html
import json
import re
import tomllib
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import inspect, select, text
from sqlalchemy.orm import Session
from webtest_support import Walker, import_into, sqlite_settings, tiny_study

from app.config import Settings
from app.db import make_engine, make_session_factory, run_write
from app.migrate import downgrade, upgrade
from app.models import StudyVersion
from app.services.importer import content_hash, import_package, load_package
from app.services.wording import describe_atom, phrase_order

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _package_pairs(slug: str) -> list[list[str]]:
    table = tomllib.loads((STUDIES / slug / "wording.toml").read_text(encoding="utf-8"))["predicates"]
    return [[k, v] for k, v in table.items()]


def test_the_plan_page_words_facts_with_the_study_s_own_phrasebook(settings: Settings, client: TestClient) -> None:
    wording = {"item-at": "the {0} waits at the {1}", "at": "the courier stands at the {0}"}
    import_into(settings, dataclasses.replace(tiny_study(), wording=wording, wording_text="[predicates]\n"))
    page = Walker(client, pid="reader").first_plan()
    assert page.status_code == 200
    initial = re.search(r'id="initial-facts"[^>]*>(.*?)</ul>', page.text, re.S)
    goal = re.search(r'id="goal-facts"[^>]*>(.*?)</ul>', page.text, re.S)
    assert initial and goal
    facts = [html.unescape(f) for f in re.findall(r"<li>(.*?)</li>", initial.group(1))]
    # The phrasebook's sentences, in its order (item-at before at), then the generic wording.
    assert facts == ["the box waits at the depot", "the courier stands at the depot", "hand free"]
    assert html.unescape(goal.group(1)).count("the box waits at the dock") == 1


def test_shipped_wording_is_stored_with_the_version_and_is_part_of_its_content(settings: Settings) -> None:
    package = load_package(STUDIES / "car")
    assert list(package.wording.items())[:2] == [("autonomous", "{0} is the autonomous car"),
                                                  ("policecar", "{0} is a police car")]
    engine = make_engine(settings)
    try:
        with make_session_factory(engine)() as session:
            run_write(session, lambda s: import_package(s, package))
            version = session.scalar(select(StudyVersion))
            assert version.wording_text == package.wording_text
            assert version.wording == _package_pairs("car")
    finally:
        engine.dispose()
    reworded = dataclasses.replace(package, wording_text=package.wording_text.replace("police car", "patrol car"))
    assert content_hash(reworded) != content_hash(package)
    assert content_hash(dataclasses.replace(package, wording={}, wording_text="")) != content_hash(package)


def test_phrasebook_words_and_order() -> None:
    book = {"at": "{0} is at {1}", "slow": "{0} is driving slowly"}
    assert describe_atom("(at car1 lane2)", book) == "car1 is at lane2"
    assert describe_atom("(not (slow car1))", book) == "not: car1 is driving slowly"
    assert describe_atom("(road a b)", book) == "a road b"
    assert describe_atom("(road a b)", {}) == "a road b"
    assert sorted(["(road a b)", "(slow c)", "(at c l)"], key=phrase_order(book)) == [
        "(at c l)", "(slow c)", "(road a b)"]


def _backfill(settings: Settings) -> None:
    """Versions stored at revision 0001 (car, delivery and a generic one) upgraded to 0002."""
    upgrade(settings, "0001")
    engine = make_engine(settings)
    try:
        with engine.begin() as conn:
            for n, renderer in enumerate(("car", "delivery", "generic"), start=1):
                conn.execute(text("INSERT INTO studies (id, slug, is_open, current_phase, assignment_seq, created_at) "
                                  "VALUES (:n, :slug, true, 'train', 0, CURRENT_TIMESTAMP)"), {"n": n, "slug": renderer})
                conn.execute(text(
                    "INSERT INTO study_versions (id, study_id, number, content_hash, name, description, instructions, "
                    "consent, threshold, settings, robot_text, human_text, mapping_text, questionnaire_text, "
                    "questionnaire, source_path, imported_at) VALUES (:n, :n, 1, 'h', 'n', '', '', '', 0.7, :settings, "
                    "'', '', '', '', '[]', '', CURRENT_TIMESTAMP)"),
                    {"n": n, "settings": json.dumps({"renderer": renderer})})
        upgrade(settings)
        with Session(engine) as s:
            stored = {v.study_id: (v.wording, v.wording_text) for v in s.scalars(select(StudyVersion))}
        # The frozen phrasebooks are exactly what the packages now carry in wording.toml.
        assert stored == {1: (_package_pairs("car"), ""), 2: (_package_pairs("delivery"), ""), 3: ([], "")}
        downgrade(settings, "0001")
        columns = {c["name"] for c in inspect(engine).get_columns("study_versions")}
        assert "wording" not in columns and "wording_text" not in columns
        with engine.connect() as conn:
            assert conn.execute(text("SELECT count(*) FROM study_versions")).scalar() == 3
        assert upgrade(settings).up_to_date
    finally:
        engine.dispose()


def test_migration_0002_backfills_wording_on_sqlite(tmp_path: Path) -> None:
    _backfill(sqlite_settings(tmp_path))


def test_migration_0002_backfills_wording_on_postgresql(pg_url: str) -> None:
    _backfill(Settings(environment="test", database_url=pg_url, secret_key="s" * 40))


@pytest.mark.parametrize("slug", ["car", "delivery"])
def test_shipped_packages_reimport_as_a_new_version_only_because_of_wording(settings: Settings, slug: str) -> None:
    package = load_package(STUDIES / slug)
    before = dataclasses.replace(package, wording={}, wording_text="")
    engine = make_engine(settings)
    try:
        with make_session_factory(engine)() as session:
            assert run_write(session, lambda s: import_package(s, before)).version == 1
            result = run_write(session, lambda s: import_package(s, package))
            assert (result.status, result.version) == ("updated", 2)
    finally:
        engine.dispose()
