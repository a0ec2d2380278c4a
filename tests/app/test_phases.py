"""What a newcomer is offered, per phase: a phase without plans (or without free places) is not
offered and says why, each phase assigns by its own settings, and the consent and instructions
follow what the phase has. Study texts render as paragraphs, escaped."""

from __future__ import annotations

from datetime import timedelta

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session
from webtest_support import Walker, csrf_of, import_into, tiny_study

from app.config import Settings
from app.db import make_engine, make_session_factory, run_write
from app.models import Participant, Plan, PlanSlot, Study, StudyVersion, utcnow
from app.services.importer import import_package
from app.services.offer import StudyOffer, study_offer
from app.templating import paragraphs


def set_phase(engine, phase: str) -> None:  # type: ignore[no-untyped-def]
    with Session(engine) as s:
        s.execute(Study.__table__.update().values(current_phase=phase))
        s.commit()


def offer_of(engine) -> StudyOffer:  # type: ignore[no-untyped-def]
    with Session(engine) as s:
        return study_offer(s, study=s.scalar(select(Study)), now=utcnow())


def participants(engine) -> int:  # type: ignore[no-untyped-def]
    with Session(engine) as s:
        return s.scalar(select(func.count()).select_from(Participant)) or 0


# --- a phase without plans --------------------------------------------------------------------


def test_a_phase_without_plans_is_not_offered_and_says_why(settings: Settings, client: TestClient, engine) -> None:
    import_into(settings, tiny_study(plans=6, test_plans=0))
    consent_page = client.get("/s/tiny")  # shown while the training phase was on
    set_phase(engine, "test")

    assert "Tiny courier study" not in client.get("/").text
    link = client.get("/s/tiny")
    assert link.status_code == 410 and "Nothing to label right now" in link.text
    assert 'name="csrf"' not in link.text and "no places" not in link.text.lower()
    late = client.post("/s/tiny/consent", data={"csrf": csrf_of(consent_page.text), "decision": "consent"})
    assert late.status_code == 410 and "no plans for new participants" in late.text
    assert participants(engine) == 0

    offer = offer_of(engine)
    assert (offer.offered, offer.not_offered, offer.phase.name, offer.phase.plans) == (False, "no_plans", "test", 0)
    assert offer.not_offered_reason is not None and "test phase has no plans in version 1" in offer.not_offered_reason

    set_phase(engine, "train")
    offer = offer_of(engine)
    assert (offer.offered, offer.not_offered, offer.not_offered_reason) == (True, None, None)
    assert "Tiny courier study" in client.get("/").text and client.get("/s/tiny").status_code == 200


def test_a_full_phase_is_not_offered_to_newcomers(settings: Settings, client: TestClient, engine) -> None:
    import_into(settings, tiny_study(plans=3, k=1, n=3))
    early = TestClient(client.app, follow_redirects=False).get("/s/tiny")  # a newcomer's open consent page
    first = Walker(client, pid="first")
    first.first_plan()
    assert "Tiny courier study" not in client.get("/").text
    newcomer = TestClient(client.app, follow_redirects=False)
    link = newcomer.get("/s/tiny", params={"PROLIFIC_PID": "second"})
    assert link.status_code == 410 and "No places left" in link.text and 'name="csrf"' not in link.text
    offer = offer_of(engine)
    assert offer.not_offered == "full" and offer.free_plans == 0
    assert "a participant needs 3" in (offer.not_offered_reason or "")
    # Whoever had the consent page open before the last places went may still consent, and
    # learns at the start (where slots are claimed) that nothing is left.
    late = Walker(TestClient(client.app, follow_redirects=False), pid="late")
    late.client.cookies.update(early.cookies)
    consented = late.client.post("/s/tiny/consent", data={"csrf": csrf_of(early.text), "decision": "consent"})
    assert consented.status_code == 303
    assert late.follow(late.start()).url.path == "/s/tiny/full"
    # The first participant is unaffected: they resume their plan.
    assert "/plans/" in str(first.current().url)


def test_a_closed_study_is_not_offered(settings: Settings, client: TestClient, engine) -> None:
    import_into(settings, tiny_study())
    with Session(engine) as s:
        s.execute(Study.__table__.update().values(is_open=False))
        s.commit()
    assert client.get("/s/tiny").status_code == 410
    assert offer_of(engine).not_offered == "closed"


# --- per-phase settings -----------------------------------------------------------------------


def test_each_phase_assigns_by_its_own_settings(settings: Settings, client: TestClient, engine) -> None:
    import_into(settings, tiny_study(plans=6, test_plans=4, k=2, n=3,
                                     test_settings={"participants_per_plan": 3, "plans_per_participant": 2,
                                                    "lease_minutes": 5}))
    with Session(engine) as s:
        slots = dict(s.execute(select(Plan.phase, func.count(PlanSlot.id)).join(PlanSlot, PlanSlot.plan_id == Plan.id)
                               .group_by(Plan.phase)).all())
        assert slots == {"train": 6 * 2, "test": 4 * 3}
        stored = s.scalar(select(StudyVersion.settings))
        assert stored["phases"] == {"test": {"participants_per_plan": 3, "plans_per_participant": 2,
                                             "lease_minutes": 5}}

    trainee = Walker(client, pid="trainee")
    trainee.follow(trainee.consent())
    assert "label the actions of 3 plans, then answer 2 short questions" in client.get("/s/tiny/instructions").text
    trainee.start()
    set_phase(engine, "test")
    before = utcnow()
    testers = [Walker(TestClient(client.app, follow_redirects=False), pid=f"tester-{i}") for i in range(7)]
    testers[0].follow(testers[0].consent())
    page = testers[0].client.get("/s/tiny/instructions").text
    assert "label the actions of 2 plans." in page and "question" not in page
    testers[0].start()
    for walker in testers[1:6]:
        walker.follow(walker.consent())
        walker.start()
    # 4 test plans x 3 places / 2 plans each: six testers placed, the seventh finds no places.
    assert testers[6].open_link().status_code == 410
    assert offer_of(engine).not_offered == "full"

    with Session(engine) as s:
        by_pid = {p.external_id: p for p in s.scalars(select(Participant))}
        assert len(by_pid["trainee"].assignments) == 3
        got = {pid: len(p.assignments) for pid, p in by_pid.items() if p.phase == "test"}
        assert sorted(got.values()) == [2] * 6
        held = s.execute(select(PlanSlot.lease_expires_at).join(Plan, Plan.id == PlanSlot.plan_id)
                         .where(Plan.phase == "test", PlanSlot.assignment_id.is_not(None))).scalars().all()
        assert len(held) == 12
        assert all(before + timedelta(minutes=5) <= at <= utcnow() + timedelta(minutes=5) for at in held)


def test_per_phase_settings_are_content(settings: Settings) -> None:
    """Changing only [settings.test] makes a new version (its slots differ); re-importing the
    same package stays a no-op."""
    engine = make_engine(settings)
    with make_session_factory(engine)() as session:
        first = run_write(session, lambda s: import_package(s, tiny_study(test_plans=2)))  # type: ignore[arg-type]
        same = run_write(session, lambda s: import_package(s, tiny_study(test_plans=2)))  # type: ignore[arg-type]
        changed = run_write(session, lambda s: import_package(  # type: ignore[arg-type]
            s, tiny_study(test_plans=2, test_settings={"participants_per_plan": 5})))
    engine.dispose()
    assert (first.status, same.status, changed.status, changed.version) == ("created", "unchanged", "updated", 2)


# --- consent and instructions follow the phase --------------------------------------------------


TEXTS = {"train": {"consent": "Label plans, then answer our questionnaire."},
         "test": {"consent": "Label a few plans; that is all.", "instructions": "Watch and label, nothing more."}}


@pytest.mark.parametrize("phase", ["train", "test"])
def test_consent_and_instructions_follow_the_phase(settings: Settings, client: TestClient, engine,
                                                   phase: str) -> None:
    import_into(settings, tiny_study(plans=6, test_plans=4, k=2, n=3, phase_texts=TEXTS))
    set_phase(engine, phase)
    consent = client.get("/s/tiny").text
    walker = Walker(client, pid="reader")
    walker.follow(walker.consent())
    instructions = client.get("/s/tiny/instructions").text
    if phase == "train":
        assert "Label plans, then answer our questionnaire." in consent
        assert "label the actions of 3 plans, then answer 2 short questions" in consent
        assert "Watch each plan." in instructions and "then answer 2 short questions" in instructions
    else:
        assert "Label a few plans; that is all." in consent and "questionnaire" not in consent
        assert "question" not in consent and "question" not in instructions
        assert "label the actions of 3 plans." in consent
        assert "Watch and label, nothing more." in instructions and "Watch each plan." not in instructions


def test_a_phase_with_fewer_plans_than_asked_promises_what_it_has(settings: Settings, client: TestClient,
                                                                   engine) -> None:
    import_into(settings, tiny_study(plans=6, test_plans=2, k=2, n=3))
    set_phase(engine, "test")
    assert "2 plans to label" in client.get("/").text
    assert "label the actions of 2 plans." in client.get("/s/tiny").text
    page = Walker(client, pid="two").complete()
    assert page.url.path == "/s/tiny/done"


# --- study texts as paragraphs ----------------------------------------------------------------


def test_paragraphs_join_wrapped_lines_and_split_at_blank_lines() -> None:
    text = "A robot carries\na box.\n\n  Then it\n  rests <here> & there.\n- one\n- two\n  wrapped\n\n\n* three"
    assert str(paragraphs(text)) == ("<p>A robot carries a box.</p>\n<p>Then it rests &lt;here&gt; &amp; there.</p>\n"
                                     "<ul><li>one</li><li>two wrapped</li></ul>\n<ul><li>three</li></ul>")
    assert str(paragraphs("")) == "" and str(paragraphs(None)) == ""


def test_descriptions_over_several_lines_render_as_paragraphs(settings: Settings, client: TestClient) -> None:
    description = "An autonomous car (red) drives\namong <b>human</b> drivers.\n\nIt parks on the left."
    import_into(settings, tiny_study(description=description))
    for page in (client.get("/").text, client.get("/s/tiny").text):
        assert "<p>An autonomous car (red) drives among &lt;b&gt;human&lt;/b&gt; drivers.</p>" in page
        assert "<p>It parks on the left.</p>" in page
        assert "<br>" not in page and "<b>human</b>" not in page


def test_a_pilot_participant_turned_away_at_the_link_is_an_outcome(settings: Settings, client: TestClient,
                                                                    engine) -> None:
    """A pilot with more simulated people than places: the late ones are told what a person
    would be told, and the crowd goes on."""
    from app.pilot.browser import FormBrowser
    from app.pilot.participant import take_part

    import_into(settings, tiny_study(plans=3, k=1, n=3))
    Walker(client, pid="first").first_plan()
    with TestClient(client.app) as http:
        # `who` and `problems` are never read: the study link turns the participant away first.
        outcome = take_part(FormBrowser(http), slug="tiny", who=None, problems=[], pid="late")  # type: ignore[arg-type]
    assert (outcome.stage, outcome.labels, outcome.requests) == ("not_offered", {}, 1)
    assert participants(engine) == 1
