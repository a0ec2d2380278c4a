"""A job kind for the job-machinery tests: each task counts `steps` ticks of `tick` seconds.

Registered in worker subprocesses through EXPLICABLE_JOB_MODULES=sleepy_kind (tests/jobs on PYTHONPATH); its
result says which worker ran the task and how far it got (so a cancel's partial result shows).
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Mapping
from typing import Any

from app.jobs.context import JobCancelled, TaskContext
from app.jobs.registry import JobKind, register


def _split(_session: Any, parameters: dict[str, Any]) -> list[str]:
    return list(parameters["keys"])


def _busy(seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:  # busy: an async exception lands between bytecodes
        pass


def _busy_in_a_weakref_callback(seconds: float) -> bool:
    """Spin inside a weakref callback, where CPython reports an exception to
    `sys.unraisablehook` and drops it; True when one was dropped (the spin did not finish)."""
    finished = []

    class Box:
        pass

    def callback(_ref: object) -> None:
        _busy(seconds)
        finished.append(True)

    box = Box()
    ref = weakref.ref(box, callback)
    del box  # the callback runs here
    del ref
    return not finished


def _run(ctx: TaskContext, parameters: dict[str, Any], key: str) -> dict[str, Any]:
    """`swallow`: the ticks run inside weakref callbacks until one cancel has been dropped there,
    then as usual (so a second delivery of the cancel is needed to stop the task)."""
    steps, tick = int(parameters.get("steps", 10)), float(parameters.get("tick", 0.05))
    if key in parameters.get("fail", ()):
        raise ValueError(f"task {key} was told to fail")
    swallow = bool(parameters.get("swallow", False))
    done = 0
    try:
        with ctx.interruptible():
            for done in range(1, steps + 1):
                if swallow:
                    swallow = not _busy_in_a_weakref_callback(tick)
                else:
                    _busy(tick)
                ctx.progress(done / steps, f"tick {done} of {steps}")
    except JobCancelled:
        return {"key": key, "worker": ctx.worker, "done": done - 1, "cancelled": True}
    return {"key": key, "worker": ctx.worker, "done": done}


def _conclude(_factory: Any, _parameters: dict[str, Any], results: Mapping[str, dict[str, Any]],
              outcome: str) -> dict[str, Any]:
    return {"outcome": outcome, "tasks": dict(results)}


SLEEPY = register(JobKind("test-sleep", "Test ticks", _split, _run, _conclude))
