"""Resume codes: a participant continues on another device with a code, not with their PID.

Existing participants get a fresh code each, so they can resume too.

Revision ID: 0003
Revises: 0002
"""

from __future__ import annotations

import secrets
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# The same alphabet as app.security.RESUME_ALPHABET (a migration must not import app code that
# may change later).
_ALPHABET = "ABCDEFGHJKMNPQRSTUVWXYZ23456789"


def upgrade() -> None:
    with op.batch_alter_table("participants") as batch:
        batch.add_column(sa.Column("resume_code", sa.String(length=16), nullable=True))
    participants = sa.table("participants", sa.column("id", sa.Integer), sa.column("resume_code", sa.String))
    connection = op.get_bind()
    for (participant_id,) in connection.execute(sa.select(participants.c.id)).all():
        code = "".join(secrets.choice(_ALPHABET) for _ in range(8))
        connection.execute(participants.update().where(participants.c.id == participant_id)
                           .values(resume_code=code))
    with op.batch_alter_table("participants") as batch:
        batch.create_unique_constraint("uq_participants_study_id_resume_code", ["study_id", "resume_code"])


def downgrade() -> None:
    with op.batch_alter_table("participants") as batch:
        batch.drop_constraint("uq_participants_study_id_resume_code", type_="unique")
        batch.drop_column("resume_code")
