"""The platform's one clock: timezone-aware UTC (what every timestamp column stores)."""

from __future__ import annotations

from datetime import UTC, datetime


def utcnow() -> datetime:
    """Now, timezone-aware UTC: the only clock the platform stores."""
    return datetime.now(UTC)
