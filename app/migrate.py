"""Run Alembic migrations from Python (`explicable db upgrade`, the test fixtures, the Dockerfile).

The schema exists only through `migrations/`; nothing calls `metadata.create_all`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Engine

from app.config import Settings, project_root
from app.db import make_engine


@dataclass(frozen=True)
class MigrationStatus:
    current: str | None
    head: str

    @property
    def up_to_date(self) -> bool:
        return self.current == self.head


def alembic_config() -> Config:
    """Alembic's config pointing at the project's `migrations/` folder, wherever we run from."""
    root = project_root()
    config = Config(str(root / "alembic.ini"))
    config.set_main_option("script_location", str(root / "migrations"))
    return config


def head_revision() -> str:
    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    if head is None:  # pragma: no cover - the project always ships a revision
        raise RuntimeError("migrations/ has no revision")
    return head


def migration_status(engine: Engine) -> MigrationStatus:
    """Which revision the database is at, and the newest one shipped."""
    with engine.connect() as conn:
        current = MigrationContext.configure(conn).get_current_revision()
    return MigrationStatus(current=current, head=head_revision())


def _run(settings: Settings, step: Callable[[Config, str], None], revision: str) -> MigrationStatus:
    """Run one Alembic command on our own engine (so SQLite pragmas apply), in one transaction."""
    engine = make_engine(settings)
    try:
        config = alembic_config()
        with engine.begin() as conn:
            config.attributes["connection"] = conn
            step(config, revision)
        return migration_status(engine)
    finally:
        engine.dispose()


def upgrade(settings: Settings, revision: str = "head") -> MigrationStatus:
    """Bring the database at `settings.database_url` to `revision`; returns the new status."""
    return _run(settings, command.upgrade, revision)


def downgrade(settings: Settings, revision: str) -> MigrationStatus:
    """Take the database back to `revision` ("base" drops every table the migrations made)."""
    return _run(settings, command.downgrade, revision)
