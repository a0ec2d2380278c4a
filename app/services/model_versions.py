"""Trained models kept in the database as *model versions*, signed as `explicable train` signs them.

A version stores the two byte strings `planner.learning.seal_model` makes (the pickle and its
signed metadata, what `explicable train` writes as model.pkl and metadata.json), so loading one
goes through `planner.learning.open_model` and its checks (pickle digest, HMAC signature under
the platform key, features version) before anything is unpickled. Versions are numbered per study and never changed except for their approval; the
most recently approved one is what generation uses.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.db import run_write
from app.errors import NotFound
from app.models import ModelVersion, utcnow
from planner.learning import LoadedModel, ModelMetadata, open_model, seal_model
from planner.model_store import METADATA_FILE, MODEL_FILE, StoredModel


@dataclass(frozen=True)
class ModelVersionView:
    id: int
    number: int
    algorithm: str
    phase: str
    human_version: int | None
    human_model_hash: str
    training_set_hash: str
    samples: int
    report: dict[str, Any]
    job_id: int | None
    created_at: datetime
    approved_at: datetime | None
    approved_by: str | None

    def as_json(self) -> dict[str, Any]:
        return {"number": self.number, "algorithm": self.algorithm, "phase": self.phase,
                "human_version": self.human_version, "human_model_hash": self.human_model_hash,
                "training_set_hash": self.training_set_hash, "samples": self.samples, "job_id": self.job_id,
                "created_at": self.created_at.isoformat(timespec="seconds"),
                "approved_at": None if self.approved_at is None else self.approved_at.isoformat(timespec="seconds"),
                "approved_by": self.approved_by, "report": self.report}


def _view(row: ModelVersion) -> ModelVersionView:
    return ModelVersionView(row.id, row.number, row.algorithm, row.phase, row.human_version, row.human_model_hash,
                            row.training_set_hash, row.samples, dict(row.report), row.job_id, row.created_at,
                            row.approved_at, row.approved_by)


def store_model(session: Session, *, study_id: int, estimator: Any, metadata: ModelMetadata, phase: str,
                human_version: int | None, report: dict[str, Any], job_id: int | None = None) -> ModelVersionView:
    """Sign and store a trained model as the study's next model version (a write transaction)."""
    stored = seal_model(estimator, metadata)
    blob, document = stored.pickle, stored.metadata.decode("utf-8")

    def work(s: Session) -> ModelVersion:
        number = (s.scalar(select(func.max(ModelVersion.number)).where(ModelVersion.study_id == study_id)) or 0) + 1
        row = ModelVersion(study_id=study_id, number=number, algorithm=metadata.algorithm, phase=phase,
                           human_version=human_version, human_model_hash=metadata.human_model_hash or "",
                           training_set_hash=metadata.training_set_hash, samples=metadata.n_samples,
                           model_bytes=blob, metadata_json=document, report=report, job_id=job_id)
        s.add(row)
        s.flush()
        return row

    return _view(run_write(session, work))


def _row(session: Session, study_id: int, number: int) -> ModelVersion:
    row = session.scalar(select(ModelVersion).where(ModelVersion.study_id == study_id, ModelVersion.number == number))
    if row is None:
        raise NotFound(f"the study has no model version {number}")
    return row


def list_models(session: Session, *, study_id: int) -> list[ModelVersionView]:
    rows = session.scalars(select(ModelVersion).where(ModelVersion.study_id == study_id)
                           .order_by(ModelVersion.number.desc()))
    return [_view(r) for r in rows]


def get_model(session: Session, *, study_id: int, number: int) -> ModelVersionView:
    return _view(_row(session, study_id, number))


def approved_model(session: Session, *, study_id: int) -> ModelVersionView | None:
    """The model version generation uses: the most recently approved one."""
    row = session.scalar(select(ModelVersion).where(ModelVersion.study_id == study_id,
                                                    ModelVersion.approved_at.is_not(None))
                         .order_by(ModelVersion.approved_at.desc(), ModelVersion.number.desc()).limit(1))
    return None if row is None else _view(row)


def approve_model(session: Session, *, study_id: int, number: int, approved_by: str) -> ModelVersionView:
    """Make version `number` the one generation uses (approving again re-selects an older one)."""
    def work(s: Session) -> ModelVersion:
        row = _row(s, study_id, number)
        row.approved_at = utcnow()
        row.approved_by = approved_by
        return row

    return _view(run_write(session, work))


def load_version(session: Session, *, study_id: int, number: int) -> LoadedModel:
    """The verified estimator of a model version (`planner.learning.open_model`'s checks)."""
    row = _row(session, study_id, number)
    where = f"model version {number}"
    return open_model(StoredModel(row.model_bytes, row.metadata_json.encode("utf-8"), f"{where}:{MODEL_FILE}",
                                  f"{where}:{METADATA_FILE}"))
