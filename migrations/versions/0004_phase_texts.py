"""Per-phase texts: a study version keeps its study.toml [train] / [test] consent and instructions.

Per-phase settings ([settings.train] / [settings.test]) need no column: they are stored in the
version's `settings` JSON under "phases", and a version stored before reads as study-wide values.

Revision ID: 0004
Revises: 0003
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("study_versions") as batch:
        batch.add_column(sa.Column("phase_texts", sa.JSON(), nullable=False, server_default="{}"))


def downgrade() -> None:
    with op.batch_alter_table("study_versions") as batch:
        batch.drop_column("phase_texts")
