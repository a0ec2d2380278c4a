"""Many simulated participants taking part at once, as a study's launch looks to the server."""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait

from app.pilot.browser import FormBrowser
from app.pilot.participant import Outcome, take_part
from planner.pddl.model import Problem
from planner.simulated_participants import SimulatedParticipant

__all__ = ["run_crowd"]


def run_crowd(url: str, *, slug: str, people: Sequence[SimulatedParticipant], problems: Sequence[Problem],
              pid_prefix: str, dwell: tuple[float, float] = (0.0, 0.0), concurrency: int = 8,
              on_progress: Callable[[float], None] | None = None) -> list[Outcome]:
    """Every participant walks the study at `url` on its own connection, `concurrency` at a time;
    the outcomes in participant order. The first participant error stops the crowd with it.
    `on_progress` hears the share of participants done after each one finishes."""
    finished = [0]
    lock = threading.Lock()

    def one(who: SimulatedParticipant) -> Outcome:
        with FormBrowser.connect(url) as browser:
            outcome = take_part(browser, slug=slug, who=who, problems=problems,
                                pid=f"{pid_prefix}-{who.number:03d}", dwell=dwell)
        if on_progress is not None:
            with lock:
                finished[0] += 1
                on_progress(finished[0] / max(1, len(people)))
        return outcome

    pool = ThreadPoolExecutor(max_workers=max(1, concurrency), thread_name_prefix="participant")
    futures = [pool.submit(one, who) for who in people]
    try:
        pending = set(futures)
        while pending:
            # Short waits, not one long join: a job's cancel is delivered to this thread only
            # while it runs Python code, and the first participant error must stop the rest.
            done, pending = wait(pending, timeout=0.2, return_when=FIRST_EXCEPTION)
            for future in done:
                future.result()
    except BaseException:
        # Who has not started never starts; who is mid-walk finishes on their own thread.
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return [future.result() for future in futures]
