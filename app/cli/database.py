"""What the commands that use the platform's database share: settings, an engine, a session.

Each command opens the database with `with database_session() as session:` (or `database_engine`
when it needs the engine itself): the engine is disposed of on the way out, and a database error
(unreachable server, schema not migrated, ...) becomes one line on stderr with exit status 2 and
a hint, never a traceback. SQLAlchemy and the settings are imported inside the functions, so that
importing a command module keeps `explicable --help` and the planning commands free of the web
stack.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

from app.cli.errors import EXIT_BAD_INPUT, fail, one_line

if TYPE_CHECKING:
    from sqlalchemy import Engine
    from sqlalchemy.orm import Session

    from app.config import Settings

_UPGRADE_HINT = " (did you run `explicable db upgrade`?)"


def load_settings() -> Settings:
    """The platform's settings from the environment; a bad value is one line, exit 2."""
    from pydantic import ValidationError

    from app.config import Settings

    try:
        return Settings()
    except ValidationError as error:
        messages = "; ".join(str(e.get("msg", "")).removeprefix("Value error, ") for e in error.errors())
        fail(f"settings: {messages}")


def redact(url: str) -> str:
    """A database URL as it may be printed: the password hidden."""
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)


def database_error(settings: Settings, error: BaseException, *, hint: bool = True) -> str:
    """One line naming the database (redacted) and what the driver said."""
    detail = one_line(str(getattr(error, "orig", None) or error))
    return f"{redact(settings.database_url)}: {detail}" + (_UPGRADE_HINT if hint else "")


@contextmanager
def database_engine(settings: Settings | None = None) -> Iterator[Engine]:
    """An engine on DATABASE_URL's database, disposed of afterwards; database errors raised
    inside the block exit with one line (see the module docstring)."""
    from sqlalchemy.exc import SQLAlchemyError

    from app.db import make_engine

    settings = settings or load_settings()
    engine = make_engine(settings)
    try:
        yield engine
    except SQLAlchemyError as error:
        fail(database_error(settings, error), EXIT_BAD_INPUT)
    finally:
        engine.dispose()


@contextmanager
def database_session(settings: Settings | None = None) -> Iterator[Session]:
    """A session on DATABASE_URL's database (writes go through `app.db.run_write`)."""
    from app.db import make_session_factory

    with database_engine(settings) as engine, make_session_factory(engine)() as session:
        yield session
