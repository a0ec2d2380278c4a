"""Settings of the web platform, read once from environment variables (and an optional `.env`).

One `Settings` object, as in the full-stack FastAPI template: the database URL, the secret that
signs form tokens, where to listen. The secret has a well-known development default so that
`make run` works on a fresh clone; outside development that default is refused, because anyone
knowing it could forge a participant's forms.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

DEVELOPMENT_SECRET = "explicable-development-secret-change-me"
DEFAULT_DATA_DIR = Path("var")


@lru_cache(maxsize=1)
def project_root() -> Path:
    """The folder holding `templates/`, `static/` and `migrations/`.

    An editable install (`pip install -e .`, what `make` does) finds them beside the `app`
    package; a plain install (the Dockerfile) runs from the source folder, so the working
    directory is tried next.
    """
    beside_package = Path(__file__).resolve().parents[1]
    for candidate in (beside_package, Path.cwd()):
        if (candidate / "templates").is_dir() and (candidate / "migrations").is_dir():
            return candidate
    return beside_package


class Settings(BaseSettings):
    """Environment-driven configuration; see the README for every variable."""

    model_config = SettingsConfigDict(env_file=".env", env_file_encoding="utf-8", extra="ignore")

    environment: Literal["development", "test", "production"] = "development"
    database_url: str = ""
    secret_key: str = DEVELOPMENT_SECRET
    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=1, le=65535)
    # A form token older than this is refused ("expired"); a participant who left a tab open
    # overnight reloads the page and carries on.
    csrf_max_age_seconds: int = Field(default=12 * 3600, ge=60)
    # SQLite waits this long for another writer (PRAGMA busy_timeout), PostgreSQL for a row lock
    # (lock_timeout), before giving up; the request then gets a 503 with Retry-After, not a hang.
    sqlite_busy_timeout_ms: int = Field(default=5_000, ge=0)
    # NORMAL: an acknowledged write survives the server being killed (WAL); FULL also survives
    # a power cut, at an fsync per commit, which SQLite's one-writer-at-a-time makes the limit of
    # the whole server's write rate (see app.db).
    sqlite_synchronous: Literal["NORMAL", "FULL"] = "NORMAL"
    # Threads of one server process that use the database at once; the connection pool has
    # exactly this many connections (one per thread), so no request ever waits for the pool.
    # Few: their work is mostly Python (SQLAlchemy) under the GIL, so more threads add no
    # throughput and slow the event loop that serves /healthz and parses every request.
    # 0 (the default) means 2 on SQLite (writers take turns anyway, and every thread more is one
    # more contender for the GIL: 2 served 8-19% more requests per second than 4) and 8 on
    # PostgreSQL, where a thread spends much of a request waiting for the server's answers and
    # for commits, so more threads keep the CPU busy (measured with bench/load.py, see the README).
    db_threads: int = Field(default=0, ge=0, le=200)
    # A request that waited this long for a free database thread (the one queue, `app.db.Database.run`)
    # gets 503 + Retry-After (the waiting is first come, first served; the old behaviour was a 30 s
    # pool timeout, then 500).
    db_queue_timeout_seconds: float = Field(default=10.0, gt=0, le=60)
    # /healthz answers within this long, 503 when the database did not answer in time.
    health_timeout_seconds: float = Field(default=0.8, gt=0, le=10)
    # The whole request body may be at most this many bytes; larger requests get 413.
    max_body_bytes: int = Field(default=1_000_000, ge=1024)
    # A participant who has shown no step, given no label and submitted nothing for this long
    # gives their plans back to the pool (capped by the study's own `lease_minutes`).
    slot_idle_minutes: int = Field(default=10, ge=1)
    # New participants per client address per window; 0 turns the limit off (a lab where every
    # computer shares one address). Counted per server process.
    new_participants_per_address: int = Field(default=5, ge=0)
    new_participants_window_minutes: int = Field(default=60, ge=1)

    # Console logins: refused attempts allowed per account and per client address in the window,
    # after which logins are refused until the window has moved on.
    login_failures_per_account: int = Field(default=5, ge=1)
    login_failures_per_address: int = Field(default=20, ge=1)
    login_window_seconds: int = Field(default=15 * 60, ge=1)

    @model_validator(mode="after")
    def _defaults_and_secrets(self) -> Settings:
        if not self.database_url:
            self.database_url = f"sqlite:///{(DEFAULT_DATA_DIR / 'explicable.db').as_posix()}"
        if not self.db_threads:
            self.db_threads = 2 if self.is_sqlite else 8
        if self.environment == "production" and self.secret_key == DEVELOPMENT_SECRET:
            raise ValueError(
                "SECRET_KEY is the development default; set SECRET_KEY to a long random value "
                "(for example `python -c 'import secrets; print(secrets.token_urlsafe(48))'`)"
            )
        if self.environment == "production" and len(self.secret_key) < 32:
            raise ValueError("SECRET_KEY must be at least 32 characters outside development")
        return self

    @property
    def is_sqlite(self) -> bool:
        return self.database_url.startswith("sqlite")

    @property
    def is_production(self) -> bool:
        """Cookies are `Secure` and HSTS is sent: production runs behind HTTPS (often a TLS
        proxy, so the request's own scheme says nothing)."""
        return self.environment == "production"


def sqlite_path(database_url: str) -> Path | None:
    """The file a `sqlite:///...` URL names, or None for in-memory and non-SQLite URLs."""
    if not database_url.startswith("sqlite"):
        return None
    _, _, rest = database_url.partition(":///")
    path = rest.split("?", 1)[0]
    if not path or path == ":memory:":
        return None
    return Path(path)


def ensure_sqlite_folder(database_url: str) -> None:
    """Create the folder of a SQLite database file (./var by default) so the first run works."""
    path = sqlite_path(database_url)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings (tests build their own `Settings` and pass them explicitly)."""
    return Settings()
