"""Keep expected, asynchronously raised exceptions out of `sys.unraisablehook`.

Two mechanisms interrupt pure computation from outside: the command line's SIGALRM backstop
(`app.cli.planning`) and a job's cancel (`app.jobs.context`). Either exception can land where
CPython cannot let it travel up (a weakref callback, a `__del__`, a ctypes callback of numba's
compiler); CPython then drops it and reports it to `sys.unraisablehook`, whose default prints a
traceback to stderr. For these exceptions that is expected and handled (the alarm records that
it fired; the cancel is delivered again), so the report is dropped; every other goes on to the
hook that was there before.
"""

from __future__ import annotations

import sys
import threading
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

_LOCK = threading.Lock()
_DROPPED: Counter[type[BaseException]] = Counter()
_SAVED: Callable[[Any], None] | None = None


def _hook(report: Any) -> None:
    if not any(isinstance(report.exc_value, kind) for kind in list(_DROPPED)):
        (_SAVED or sys.__unraisablehook__)(report)


@contextmanager
def dropping_unraisable(kind: type[BaseException]) -> Iterator[None]:
    """Drop reports of `kind` while the block runs, from any thread of the process (blocks may
    overlap across threads); the previous hook is put back when the last block ends, unless
    someone replaced ours meanwhile."""
    global _SAVED
    with _LOCK:
        if not _DROPPED:
            _SAVED, sys.unraisablehook = sys.unraisablehook, _hook
        _DROPPED[kind] += 1
    try:
        yield
    finally:
        with _LOCK:
            _DROPPED[kind] -= 1
            if _DROPPED[kind] == 0:
                del _DROPPED[kind]
            if not _DROPPED:
                if sys.unraisablehook is _hook:
                    sys.unraisablehook = _SAVED or sys.__unraisablehook__
                _SAVED = None
