"""The crowd of simulated participants as a job runs it: a cancel stops it within a moment, not
after every queued participant has walked the study, and a participant's error stops the rest."""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

from app.jobs.context import JobCancelled, TaskContext
from app.pilot import crowd

# How long one participant's walk takes: a car-study walk over HTTP takes seconds.
WALK = {"seconds": 2.0}


@pytest.fixture
def walks(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Participants whose walk takes WALK's seconds (in Python, as an HTTP walk runs); the
    numbers of those who started."""
    started: list[int] = []

    @contextlib.contextmanager
    def connect(url: str) -> Iterator[None]:
        yield None

    def take_part(browser: Any, *, who: Any, **_: Any) -> str:
        started.append(who.number)
        if who.number == 99:
            raise RuntimeError("participant 99: the server answered 500")
        end = time.monotonic() + WALK["seconds"]
        while time.monotonic() < end:
            time.sleep(0.01)
        return f"outcome {who.number}"

    monkeypatch.setattr(crowd.FormBrowser, "connect", staticmethod(connect))
    monkeypatch.setattr(crowd, "take_part", take_part)
    return started


class Person:
    def __init__(self, number: int) -> None:
        self.number = number


def test_a_cancelled_job_stops_its_crowd_at_once(walks: list[int]) -> None:
    ctx = TaskContext(job_id=1, key="n20-s0", worker="test:1")
    WALK["seconds"] = 2.0
    people = [Person(i) for i in range(20)]  # 40 s of walking, one at a time
    ended: list[BaseException] = []

    def task() -> None:
        try:
            with ctx.interruptible():
                crowd.run_crowd("http://pilot", slug="car", people=people, problems=[], pid_prefix="t",  # type: ignore[arg-type]
                                concurrency=1)
        except BaseException as error:  # noqa: BLE001 - what ended the task is the assertion
            ended.append(error)

    thread = threading.Thread(target=task)
    thread.start()
    time.sleep(0.7)
    cancelled_at = time.monotonic()
    ctx.cancel()
    thread.join(timeout=5)
    assert not thread.is_alive() and time.monotonic() - cancelled_at < 1.0
    assert len(ended) == 1 and isinstance(ended[0], JobCancelled)
    time.sleep(WALK["seconds"] + 0.3)  # the one mid-walk finishes; nobody else starts
    assert walks == [0], walks


def test_the_outcomes_come_in_participant_order_and_an_error_stops_the_crowd(walks: list[int]) -> None:
    WALK["seconds"] = 0.2
    people = [Person(i) for i in range(4)]
    assert crowd.run_crowd("http://pilot", slug="car", people=people, problems=[], pid_prefix="t",  # type: ignore[arg-type]
                           concurrency=2) == [f"outcome {i}" for i in range(4)]
    walks.clear()
    failing = [Person(99)] + [Person(i) for i in range(10)]
    with pytest.raises(RuntimeError, match="participant 99"):
        crowd.run_crowd("http://pilot", slug="car", people=failing, problems=[], pid_prefix="t",  # type: ignore[arg-type]
                        concurrency=1)
    time.sleep(WALK["seconds"] + 0.3)
    assert walks == [99], walks
