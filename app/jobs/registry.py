"""Job kinds: each says how a job splits into tasks, what one task does and how the job concludes.

A kind is backend-blind: the SQLite worker, procrastinate workers and the CLI's foreground run
all call the same three functions through `app.jobs.runner`. Kinds are registered by the modules
listed in `KIND_MODULES`, imported on first use so that importing the registry stays cheap.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sqlalchemy.orm import Session, sessionmaker

    from app.jobs.context import TaskContext

#: Modules whose import registers job kinds (kept here, not scattered: one place to look).
KIND_MODULES = ("app.services.retraining", "app.services.generation", "app.services.pilot_jobs")
#: Extra modules to import, comma-separated (plug-in kinds; the tests' workers use it).
EXTRA_MODULES_ENV = "EXPLICABLE_JOB_MODULES"

JSON = dict[str, Any]


@dataclass(frozen=True)
class JobKind:
    """What a kind of job does.

    `split(session, parameters)` returns the task keys (e.g. the test problems), read inside a
    transaction when the job is started; `run(ctx, parameters, key)` does one task and returns
    its JSON result (partial, with `"cancelled": true`, when `ctx` reports a cancel);
    `conclude(session_factory, parameters, results, outcome)` turns the finished tasks' results
    into the job's result (it may write rows, e.g. a model version, and should not when
    `outcome` is "cancelled" or "failed"), called once by whichever process ends the last task.
    """

    name: str
    title: str
    split: Callable[[Session, JSON], Sequence[str]]
    run: Callable[[TaskContext, JSON, str], JSON]
    conclude: Callable[[sessionmaker[Session], JSON, Mapping[str, JSON], str], JSON]


_KINDS: dict[str, JobKind] = {}
_loaded = False


def register(kind: JobKind) -> JobKind:
    if kind.name in _KINDS and _KINDS[kind.name] is not kind:
        raise ValueError(f"job kind '{kind.name}' registered twice")
    _KINDS[kind.name] = kind
    return kind


def _load() -> None:
    global _loaded
    if not _loaded:
        extra = [m.strip() for m in os.environ.get(EXTRA_MODULES_ENV, "").split(",") if m.strip()]
        for module in (*KIND_MODULES, *extra):
            importlib.import_module(module)
        _loaded = True


def get_kind(name: str) -> JobKind:
    """The kind called `name`; `UnknownJobKind` names the known ones."""
    _load()
    try:
        return _KINDS[name]
    except KeyError:
        raise UnknownJobKind(f"no job kind '{name}' (known: {', '.join(sorted(_KINDS))})") from None


def kinds() -> dict[str, JobKind]:
    _load()
    return dict(_KINDS)


class UnknownJobKind(LookupError):
    pass
