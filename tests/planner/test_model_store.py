"""`planner.model_store`: a model sealed to bytes reads back from bytes as from a folder, the same
checks refuse tampered bytes before unpickling, and the bytes are deterministic (a database row
and a download of the same model are the same bytes)."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
from sklearn.linear_model import Ridge

from planner.errors import ModelError
from planner.learning import (
    LoadedModel,
    ModelMetadata,
    LearningError,
    library_versions,
    load_model,
    open_model,
    save_model,
    seal_model,
    train,
)
from planner.model_store import (
    METADATA_FILE,
    MODEL_FILE,
    ModelTargetExists,
    StoredModel,
    read_folder,
    seal,
    verify,
)

KEY = b"store-test-key"


@pytest.fixture(scope="module")
def model() -> tuple[Ridge, ModelMetadata]:
    X = np.array([[0.0, 0.1, 0.2], [0.5, 0.4, 0.3], [1.0, 0.9, 0.8], [0.2, 0.2, 0.2]])
    estimator = Ridge().fit(X, [1.0, 0.6, 0.1, 0.8])
    meta = ModelMetadata(1, None, "t" * 64, "ridge", {}, (), 4, 2, 2, 0, library_versions(),
                         "2026-01-01T00:00:00+00:00")
    return estimator, meta


def test_bytes_round_trip_equals_the_folder_round_trip(model, tmp_path: Path) -> None:
    estimator, meta = model
    stored = seal_model(estimator, meta, key=KEY)
    data = stored.to_bytes()
    assert data == seal_model(estimator, meta, key=KEY).to_bytes()  # deterministic
    from_bytes = open_model(StoredModel.from_bytes(data, "model version 1"), key=KEY)
    folder = save_model(tmp_path / "M", estimator, meta, key=KEY)
    from_folder = load_model(folder, key=KEY)
    assert isinstance(from_bytes, LoadedModel) and from_bytes.path is None and from_folder.path == folder
    assert from_bytes.metadata == from_folder.metadata == meta
    X = np.array([[0.3, 0.3, 0.3]])
    assert np.array_equal(from_bytes.predict(X), from_folder.predict(X))
    # The folder holds exactly the two members of the bytes.
    assert read_folder(folder).metadata == StoredModel.from_bytes(data, "x").metadata
    assert (folder / MODEL_FILE).read_bytes() == stored.pickle


def test_tampered_bytes_are_refused_before_unpickling_and_name_their_source(model) -> None:
    estimator, meta = model
    stored = seal_model(estimator, meta, key=KEY)
    evil = pickle.dumps({"not": "a model"})
    with pytest.raises(ModelError, match=r"^model version 7:model.pkl: .*sha256 differs"):
        verify(StoredModel.from_bytes(StoredModel(evil, stored.metadata).to_bytes(), "model version 7"), key=KEY)
    document = json.loads(stored.metadata)
    document["algorithm"] = "forest"
    edited = StoredModel(stored.pickle, json.dumps(document).encode())
    with pytest.raises(ModelError, match="metadata was modified"):
        verify(edited, key=KEY)
    with pytest.raises(ModelError, match="another installation"):
        verify(stored, key=b"other")
    with pytest.raises(ModelError, match="not a stored model"):
        StoredModel.from_bytes(b"not a zip", "upload.zip")


def test_seal_adds_the_envelope_and_verify_returns_the_document_without_signature() -> None:
    stored = seal({"n": 1}, {"anything": [1, 2]}, key=KEY)
    document = json.loads(stored.metadata)
    assert list(document)[:1] == ["format"] and {"model_sha256", "signature", "format_version"} <= set(document)
    verified = verify(stored, key=KEY)
    assert "signature" not in verified.document and verified.document["anything"] == [1, 2]
    assert verified.unpickle() == {"n": 1}


def test_errors_speak_of_the_library_arguments_not_of_cli_flags(model, tmp_path: Path) -> None:
    estimator, meta = model
    save_model(tmp_path / "M", estimator, meta, key=KEY)
    with pytest.raises(ModelTargetExists, match="overwrite=True") as exists:
        save_model(tmp_path / "M", estimator, meta, key=KEY)
    assert exists.value.folder == tmp_path / "M" and "--" not in str(exists.value)
    with pytest.raises(LearningError, match="folds must be at least 2") as folds:
        train([[0, 0, 0], [1, 1, 1]], [0, 1], ["a", "b"], folds=1)
    assert "--" not in str(folds.value)
    assert sorted(p.name for p in (tmp_path / "M").iterdir()) == sorted([METADATA_FILE, MODEL_FILE])
