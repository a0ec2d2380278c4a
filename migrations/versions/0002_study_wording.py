"""Study versions keep their wording (wording.toml) with the rest of the package.

Adds `study_versions.wording_text` (the file as imported, "" without one) and
`study_versions.wording` (its [predicates] table as a list of [predicate, template] pairs, in
file order: the order facts are listed to participants). Until this revision the car and
delivery phrasebooks were code in app/services/wording.py, chosen by the study's renderer; the
versions imported before it get those phrasebooks, frozen here as they were, so that a
participant in the middle of a study keeps seeing the same sentences.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-15 02:50:00
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# The phrasebooks of app/services/wording.py at revision 0001, per renderer.
_PHRASEBOOKS: dict[str, tuple[tuple[str, str], ...]] = {
    "car": (
        ("autonomous", "{0} is the autonomous car"),
        ("policecar", "{0} is a police car"),
        ("at", "{0} is at {1} in lane {2}"),
        ("next", "{1} comes after {0}"),
        ("leftof", "lane {0} is left of lane {1}"),
        ("occupied", "{0} in lane {1} is blocked"),
        ("hazard", "hazard at {0} in lane {1}"),
        ("pedestrian", "a pedestrian at {0}, lane {1}"),
        ("besideemergency", "{0} in lane {1} is beside an emergency vehicle"),
        ("speedlimit", "low speed limit at {0} in lane {1}"),
        ("parkingspot", "free parking space at {0} in lane {1}"),
        ("stopallowed", "stopping is allowed at {0} in lane {1}"),
        ("leftlighton", "{0}'s left turn signal is on"),
        ("rightlighton", "{0}'s right turn signal is on"),
        ("squeezingleft", "{0} is a third of the way into the lane on its left"),
        ("squeezingleft2", "{0} is two thirds of the way into the lane on its left"),
        ("squeezingright", "{0} is a third of the way into the lane on its right"),
        ("squeezingright2", "{0} is two thirds of the way into the lane on its right"),
        ("slow", "{0} is driving slowly"),
        ("stopped", "{0} is stopped"),
        ("stopsign", "stop sign at {0} in lane {1}"),
        ("straight", "straight on from {0} ({1}) leads to {2} ({3})"),
        ("leftturn", "turning left from {0} ({1}) leads to {2} ({3})"),
        ("rightturn", "turning right from {0} ({1}) leads to {2} ({3})"),
        ("waiting1", "{0} has waited at the stop sign once"),
        ("waiting2", "{0} has waited at the stop sign twice"),
        ("waiting3", "{0} has waited at the stop sign three times"),
        ("clock", "the time is {0}"),
        ("nexttick", "{1} comes after {0}"),
        ("clearedfor", "from {1} on, every car with priority over {0} has crossed"),
        ("crossesat", "{0} crosses at {1}"),
    ),
    "delivery": (
        ("robotat", "the robot is in the {0}"),
        ("holding", "the robot holds {0}"),
        ("onplace", "{0} stands on the {1}"),
        ("on", "{0} is on top of {1}"),
        ("path", "the robot can drive from the {0} to the {1}"),
        ("placeat", "{0} is in the {1}"),
        ("tray", "{0} is the robot's tray"),
        ("emptyplace", "nothing is on the {0}"),
        ("inplace", "{0} is in the stack on the {1}"),
        ("clear", "nothing is on top of {0}"),
        ("handempty", "the robot's gripper is empty"),
    ),
}


def upgrade() -> None:
    op.add_column("study_versions", sa.Column("wording_text", sa.Text(), server_default="", nullable=False))
    op.add_column("study_versions", sa.Column("wording", sa.JSON(), server_default=sa.text("'[]'"),
                                              nullable=False))
    versions = sa.table("study_versions", sa.column("id", sa.Integer()), sa.column("settings", sa.JSON()),
                        sa.column("wording", sa.JSON()))
    connection = op.get_bind()
    for row in connection.execute(sa.select(versions.c.id, versions.c.settings)).all():
        settings = row.settings if isinstance(row.settings, dict) else json.loads(row.settings or "{}")
        book = _PHRASEBOOKS.get(str(settings.get("renderer") or "generic"))
        if book:
            connection.execute(versions.update().where(versions.c.id == row.id)
                               .values(wording=[list(pair) for pair in book]))


def downgrade() -> None:
    # SQLite (3.35+) drops a plain column in place; batch mode's table copy is not needed.
    op.drop_column("study_versions", "wording")
    op.drop_column("study_versions", "wording_text")
