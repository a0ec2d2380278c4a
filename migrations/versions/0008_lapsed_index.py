"""A partial index on the assignments that lapsed, by participant.

Every "shown" and label the short way checks that none of the participant's plans lapsed
(`app.services.step_rules`). With no index that narrows assignments to the lapsed ones,
PostgreSQL answered it by reading the whole table: a launch's every request paid for every
assignment there was, and with 500 participants that was half of the database's CPU.

Revision ID: 0008
Revises: 0007
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

LAPSED = sa.text("status = 'lapsed'")


def upgrade() -> None:
    op.create_index("ix_assignments_lapsed", "assignments", ["participant_id"],
                    postgresql_where=LAPSED, sqlite_where=LAPSED)


def downgrade() -> None:
    op.drop_index("ix_assignments_lapsed", table_name="assignments")
