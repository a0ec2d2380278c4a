"""What a running task sees: progress, a log, and cancellation.

Cancelling has to stop a reconciliation search or a grid search within a second or two, and
neither polls anything. So a task marks the stretch of pure computation it may be interrupted
in (`with ctx.interruptible():`); when the job is cancelled meanwhile, the watcher thread
raises `JobCancelled` in the task's thread (CPython's asynchronous exception, delivered at the
next bytecode, i.e. between two numba kernel calls). Outside such a stretch the task only sees
`ctx.cancelled` and `ctx.check()`, so its database writes are never torn. What the task found
before the cancel (e.g. candidates streamed by `on_improvement`) stays in its own variables and
goes into its partial result.
"""

from __future__ import annotations

import ctypes
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from app.unraisable import dropping_unraisable


class JobCancelled(BaseException):  # noqa: N818 (like KeyboardInterrupt: nothing may swallow it)
    """Raised in a task whose job was cancelled. A BaseException, so no `except Exception` in
    library code swallows it."""


ProgressCallback = Callable[[float, str], None]


class TaskContext:
    """Progress, log and cancel state of one task, shared between its thread and the watcher."""

    def __init__(self, *, job_id: int, key: str, worker: str, session_factory: Any = None,
                 on_progress: ProgressCallback | None = None) -> None:
        #: Sessions on the job's database: a task reads its inputs and writes its rows with them
        #: (short transactions, never across the computation).
        self.session_factory = session_factory
        self.job_id = job_id
        self.key = key
        self.worker = worker
        self._on_progress = on_progress
        self._lock = threading.Lock()
        self._fraction = 0.0
        self._text = ""
        self._dirty = False
        self._log: list[str] = []
        self._cancelled = threading.Event()
        self._thread_id: int | None = None
        self._interruptible = 0

    # -- called by the task ------------------------------------------------------------------

    def progress(self, fraction: float, text: str | None = None) -> None:
        """Report how far the task is (0..1) and what it does now (one line)."""
        with self._lock:
            self._fraction = min(1.0, max(0.0, float(fraction)))
            if text is not None:
                self._text = " ".join(text.split())[:500]
            self._dirty = True
            fraction_now, text_now = self._fraction, self._text
        if self._on_progress is not None:
            self._on_progress(fraction_now, text_now)

    def log(self, line: str) -> None:
        """Append a line to the job's log (timestamped when written)."""
        stamp = time.strftime("%H:%M:%S", time.gmtime())
        with self._lock:
            self._log.append(f"{stamp} [{self.key}] {' '.join(line.split())}")

    @property
    def cancelled(self) -> bool:
        return self._cancelled.is_set()

    def check(self) -> None:
        """Raise `JobCancelled` if the job was cancelled (for loops between steps)."""
        if self._cancelled.is_set():
            raise JobCancelled(self.key)

    @contextmanager
    def interruptible(self) -> Iterator[None]:
        """A stretch of pure computation that a cancel interrupts with `JobCancelled`."""
        self.check()
        with self._lock:
            self._thread_id = threading.get_ident()
            self._interruptible += 1
        try:
            with dropping_unraisable(JobCancelled):
                yield
        except SystemError as error:
            # The cancel arrived inside a compiled (numba) kernel: CPython reports the pending
            # JobCancelled as "returned a result with an exception set". It is still the cancel.
            if self._cancelled.is_set():
                raise JobCancelled(self.key) from error
            raise
        finally:
            with self._lock:
                self._interruptible -= 1
                if self._interruptible == 0 and self._thread_id is not None:
                    # Withdraw an exception raised but not yet delivered: it must not fire later.
                    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self._thread_id), None)
        self.check()

    # -- called by the watcher ---------------------------------------------------------------

    def cancel(self) -> None:
        """Mark cancelled; interrupt the task if it is inside `interruptible()`.

        The watcher calls it again on every poll until the task has stopped: CPython drops an
        exception raised while the thread runs a weakref callback or a `__del__` (it goes to
        `sys.unraisablehook`), so one delivery can be lost, and the next one is not."""
        self._cancelled.set()
        with self._lock:
            if self._interruptible and self._thread_id is not None:
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self._thread_id),
                                                           ctypes.py_object(JobCancelled))

    def take_updates(self) -> tuple[tuple[float, str] | None, list[str]]:
        """(progress if it changed since the last call, new log lines)."""
        with self._lock:
            progress = (self._fraction, self._text) if self._dirty else None
            self._dirty = False
            lines, self._log = self._log, []
        return progress, lines

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return {"progress": self._fraction, "text": self._text}
