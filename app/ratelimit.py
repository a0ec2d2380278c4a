"""A sliding-window counter per client address, for the limits participants can run into.

New participants per address (`new_participants_per_address` per
`new_participants_window_minutes`) keep one client from taking every place of a study in
seconds; wrong resume codes per address keep anyone from guessing codes. The counts live in the
server process (with `--workers N` each process counts for itself, so the effective limit is up
to N times the setting); a limit of 0 is off.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque

from app.errors import TooManyRequests


class RateLimit:
    def __init__(self, limit: int, window_seconds: float, message: str) -> None:
        self.limit = limit
        self.window = window_seconds
        self.message = message
        self._events: dict[str, deque[float]] = {}
        self._lock = threading.Lock()

    def _recent(self, key: str, now: float) -> deque[float]:
        events = self._events.setdefault(key, deque())
        while events and events[0] <= now - self.window:
            events.popleft()
        return events

    def check(self, key: str, *, now: float | None = None) -> None:
        """Raise `TooManyRequests` (with Retry-After) if `key` used up its limit."""
        if self.limit <= 0:
            return
        now = time.monotonic() if now is None else now
        with self._lock:
            events = self._recent(key, now)
            if len(events) >= self.limit:
                raise TooManyRequests(self.message, retry_after=max(1, math.ceil(events[0] + self.window - now)))

    def record(self, key: str, *, now: float | None = None) -> None:
        if self.limit <= 0:
            return
        now = time.monotonic() if now is None else now
        with self._lock:
            self._recent(key, now).append(now)
            if len(self._events) > 100_000:  # forget idle addresses rather than grow for ever
                for stale in [k for k, v in self._events.items() if not v or v[-1] <= now - self.window]:
                    del self._events[stale]
