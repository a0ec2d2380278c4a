"""A study version keeps the package it was imported from, as a zip of its files.

Zip uploads are unpacked into a temporary folder and folder imports may move, so the version's
`source_path` is no lasting way back to its files; the archive is. Jobs that need the package
itself (a pilot run from the dashboard imports it into a throwaway server) read it from here.
Versions imported before this revision have none (NULL): re-import them to pilot from the console.

Revision ID: 0007
Revises: 0006
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("study_versions") as batch:
        batch.add_column(sa.Column("package_zip", sa.LargeBinary(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("study_versions") as batch:
        batch.drop_column("package_zip")
