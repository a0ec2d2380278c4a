"""Model selection grouped by problem, and the signed model folder."""

from __future__ import annotations

import json
import os
import stat
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sklearn.ensemble import AdaBoostRegressor, RandomForestRegressor
from sklearn.linear_model import Ridge
from sklearn.tree import DecisionTreeRegressor

from planner.errors import ModelError
from planner.learning import (
    ALGORITHMS,
    FEATURES_VERSION,
    LearningError,
    ModelMismatch,
    ModelVersionWarning,
    ModelWarning,
    check_human_model,
    human_model_hash,
    load_model,
    make_metadata,
    save_model,
    train,
    training_set_hash,
)

KEY = b"test-platform-key"


def small_grids(seed: int = 0):
    """The four algorithms with grids small enough for a unit test (the shapes of the defaults)."""
    return {
        "ridge": (Ridge(random_state=seed), {"alpha": [0.01, 1.0]}),
        "adaboost": (AdaBoostRegressor(estimator=DecisionTreeRegressor(random_state=seed), random_state=seed),
                     {"n_estimators": [10], "estimator__max_depth": [3], "estimator__min_samples_split": [2]}),
        "decision_tree": (DecisionTreeRegressor(random_state=seed),
                          {"max_depth": [3, None], "min_samples_split": [2, 5]}),
        "random_forest": (RandomForestRegressor(random_state=seed),
                          {"n_estimators": [10], "max_depth": [None], "min_samples_split": [2, 5]}),
    }


def synthetic(n_problems: int = 8, per_problem: int = 12, noise: float = 0.02, seed: int = 1):
    """Scores a known smooth function of (dA, dC, dS), as the paper's regression presumes."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, (n_problems * per_problem, 3))
    y = 1 - 0.5 * X[:, 0] - 0.3 * X[:, 1] ** 2 - 0.2 * X[:, 2] + rng.normal(0, noise, len(X))
    groups = [f"problem-{i // per_problem}" for i in range(len(X))]
    return X, y, groups


@pytest.fixture(scope="module")
def report():
    X, y, groups = synthetic()
    return train(X, y, groups, seed=0, grids=small_grids())


def test_known_function_is_learned_with_high_held_out_r2(report):
    assert [s.algorithm for s in report.scores] == list(ALGORITHMS)
    assert report.folds == 5 and report.n_groups == 8 and report.n_samples == 96
    for s in report.scores:
        assert s.fit_r2 > 0.8, s
        assert s.heldout_r2 > 0.6, s
        assert len(s.heldout_fold_r2) == 5
    # The function is linear up to a small square: Ridge generalises best, and is kept.
    best = max(report.scores, key=lambda s: s.heldout_r2)
    assert report.chosen == best.algorithm == "ridge"
    assert report.score("ridge").heldout_r2 > 0.95


def test_held_out_folds_are_grouped_by_problem():
    # Each problem gets a random score and features that identify the problem: a learner can
    # memorise problems it has seen (fit R^2 ~ 1) but cannot predict a held-out problem. An
    # ungrouped split would leak the problem into training and report a high held-out R^2.
    rng = np.random.default_rng(3)
    n_problems, per = 10, 8
    centres = rng.uniform(0, 1, (n_problems, 3))
    X = np.repeat(centres, per, axis=0) + rng.normal(0, 1e-3, (n_problems * per, 3))
    y = np.repeat(rng.uniform(0, 1, n_problems), per)
    groups = [f"p{i // per}" for i in range(len(X))]
    r = train(X, y, groups, seed=0, algorithms=("decision_tree",), grids=small_grids())
    s = r.score("decision_tree")
    assert s.fit_r2 > 0.99
    assert s.heldout_r2 < 0.5
    # Sanity of the argument: the same data with every row its own "problem" leaks, and scores high.
    leaky = train(X, y, [str(i) for i in range(len(X))], seed=0, algorithms=("decision_tree",),
                  grids=small_grids())
    assert leaky.score("decision_tree").heldout_r2 > 0.9


def test_folds_are_capped_by_the_number_of_problems():
    X, y, groups = synthetic(n_problems=3)
    r = train(X, y, groups, folds=5, algorithms=("ridge",), grids=small_grids())
    assert r.folds == 3
    # Two problems: each outer training fold holds one problem, the nested search falls back to
    # ungrouped folds inside it, and the held-out problem is still never seen.
    X2, y2, groups2 = synthetic(n_problems=2)
    r2 = train(X2, y2, groups2, algorithms=("ridge",), grids=small_grids())
    assert r2.folds == 2 and len(r2.score("ridge").heldout_fold_r2) == 2


def test_training_is_deterministic():
    X, y, groups = synthetic(n_problems=5, per_problem=8)
    a = train(X, y, groups, seed=7, grids=small_grids(7))
    b = train(X, y, groups, seed=7, grids=small_grids(7))
    assert a.scores == b.scores and a.chosen == b.chosen
    assert np.array_equal(a.estimator.predict(X), b.estimator.predict(X))


def test_bad_training_data_is_refused():
    X, y, groups = synthetic(n_problems=2)
    with pytest.raises(LearningError, match="at least 2 problems"):
        train(X, y, ["same"] * len(X))
    with pytest.raises(LearningError, match=r"\(n, 3\)"):
        train(X[:, :2], y, groups)
    with pytest.raises(LearningError, match="equally many"):
        train(X, y[:-1], groups)
    bad = X.copy()
    bad[0, 0] = np.nan
    with pytest.raises(LearningError, match="finite"):
        train(bad, y, groups)
    with pytest.raises(LearningError, match="unknown algorithm"):
        train(X, y, groups, algorithms=("svm",))


# ------------------------------------------------------------------------------ storage

@pytest.fixture()
def saved(tmp_path, report):
    X, y, groups = synthetic()
    meta = make_metadata(report, training_hash=training_set_hash(X, y, groups),
                         human_hash=human_model_hash("(define (domain h))"))
    folder = save_model(tmp_path / "MODEL", report.estimator, meta, key=KEY)
    return folder, X


def edit_metadata(folder: Path, edit: Callable[[dict[str, Any]], object]) -> None:
    """Rewrite the saved metadata.json through `edit`, as anyone with write access to the folder could."""
    document = json.loads((folder / "metadata.json").read_text())
    edit(document)
    (folder / "metadata.json").write_text(json.dumps(document))


def test_round_trip_keeps_predictions_and_metadata(saved, report):
    folder, X = saved
    loaded = load_model(folder, key=KEY)
    assert np.array_equal(loaded.predict(X), report.estimator.predict(X))
    m = loaded.metadata
    assert m.features_version == FEATURES_VERSION
    assert m.algorithm == report.chosen and m.scores == report.scores
    assert m.human_model_hash == human_model_hash("(define (domain h))")
    assert set(m.versions) == {"python", "sklearn", "numpy"}
    document = json.loads((folder / "metadata.json").read_text())
    for key in ("format_version", "features_version", "human_model_hash", "training_set_hash", "scores",
                "algorithm", "versions", "model_sha256", "signature"):
        assert key in document
    # Loading through a file inside the folder works too.
    assert load_model(folder / "metadata.json", key=KEY).metadata == m


def test_modified_pickle_is_refused_before_unpickling(saved):
    folder, _ = saved
    blob = (folder / "model.pkl").read_bytes()
    (folder / "model.pkl").write_bytes(blob[:-1] + bytes([blob[-1] ^ 1]))
    with pytest.raises(ModelError, match="sha256 differs"):
        load_model(folder, key=KEY)


def test_foreign_pickle_with_its_own_digest_is_refused(saved):
    # An attacker replaces the pickle AND updates the recorded sha256: the signature catches it.
    import hashlib
    import pickle
    folder, _ = saved
    evil = pickle.dumps({"not": "a model"})
    (folder / "model.pkl").write_bytes(evil)
    edit_metadata(folder, lambda document: document.update(model_sha256=hashlib.sha256(evil).hexdigest()))
    with pytest.raises(ModelError, match="signature does not verify"):
        load_model(folder, key=KEY)


def test_edited_metadata_is_refused(saved):
    folder, _ = saved
    edit_metadata(folder, lambda document: document.update(human_model_hash=None))  # e.g. to dodge the M_H check
    with pytest.raises(ModelError, match="metadata was modified"):
        load_model(folder, key=KEY)


def test_model_of_another_installation_is_refused(saved):
    folder, _ = saved
    with pytest.raises(ModelError, match="another installation"):
        load_model(folder, key=b"someone else's key")


def test_unsigned_or_foreign_folders_are_refused(saved, tmp_path):
    folder, _ = saved
    edit_metadata(folder, lambda document: document.pop("signature"))
    with pytest.raises(ModelError, match="unsigned"):
        load_model(folder, key=KEY)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "metadata.json").write_text('{"format": "something"}')
    (tmp_path / "other" / "model.pkl").write_bytes(b"")
    with pytest.raises(ModelError, match="not an explicable model"):
        load_model(tmp_path / "other", key=KEY)
    with pytest.raises(ModelError, match="no such model folder"):
        load_model(tmp_path / "missing", key=KEY)
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "metadata.json").write_text("{}")
    with pytest.raises(ModelError, match="missing"):
        load_model(tmp_path / "half", key=KEY)


def test_features_version_mismatch_is_refused_and_library_mismatch_warns(tmp_path, report):
    old = make_metadata(report, training_hash="x", human_hash=None, features_version=FEATURES_VERSION + 1)
    save_model(tmp_path / "old", report.estimator, old, key=KEY)
    with pytest.raises(ModelError, match="features version"):
        load_model(tmp_path / "old", key=KEY)
    meta = make_metadata(report, training_hash="x", human_hash=None)
    other = type(meta)(**{**meta.__dict__, "versions": {**meta.versions, "sklearn": "0.0.1"}})
    save_model(tmp_path / "libs", report.estimator, other, key=KEY)
    with pytest.warns(ModelVersionWarning, match="sklearn 0.0.1"):
        load_model(tmp_path / "libs", key=KEY)


def test_save_never_clobbers_other_files(tmp_path, report):
    meta = make_metadata(report, training_hash="x", human_hash=None)
    folder = tmp_path / "M"
    save_model(folder, report.estimator, meta, key=KEY)
    with pytest.raises(ModelError, match="not empty"):
        save_model(folder, report.estimator, meta, key=KEY)
    save_model(folder, report.estimator, meta, key=KEY, overwrite=True)
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(ModelError, match="other than a model"):
        save_model(folder, report.estimator, meta, key=KEY, overwrite=True)
    assert (folder / "notes.txt").read_text() == "mine"
    assert sorted(p.name for p in folder.iterdir()) == ["metadata.json", "model.pkl", "notes.txt"]


def test_platform_key_file_is_created_private_and_reused(tmp_path, monkeypatch, report):
    monkeypatch.delenv("EXPLICABLE_MODEL_KEY", raising=False)
    key_file = tmp_path / "keys" / "model.key"
    monkeypatch.setenv("EXPLICABLE_MODEL_KEY_FILE", str(key_file))
    meta = make_metadata(report, training_hash="x", human_hash=None)
    with pytest.raises(ModelError, match="never written a model"):
        load_model(save_model(tmp_path / "A", report.estimator, meta, key=KEY))
    save_model(tmp_path / "B", report.estimator, meta)
    assert stat.S_IMODE(os.stat(key_file).st_mode) == 0o600
    load_model(tmp_path / "B")
    monkeypatch.setenv("EXPLICABLE_MODEL_KEY", "env key wins")
    with pytest.raises(ModelError, match="another installation"):
        load_model(tmp_path / "B")


def test_check_human_model():
    text = "(define (domain h)\n (:action a))\n"
    meta = make_metadata(train(*synthetic(n_problems=2, per_problem=4), algorithms=("ridge",),
                               grids=small_grids()), training_hash="x", human_hash=human_model_hash(text))
    assert check_human_model(meta, text, False) is None
    assert check_human_model(meta, text.replace("\n", "\r\n"), False) is None  # line endings
    with pytest.raises(ModelMismatch, match="allow the mismatch") as refused:
        check_human_model(meta, text + " ", False)
    assert "--" not in str(refused.value)  # the library names no CLI flag; the CLI translates
    assert (refused.value.trained, refused.value.current) == (human_model_hash(text), human_model_hash(text + " "))
    with pytest.warns(ModelWarning, match="as allowed"):
        assert check_human_model(meta, text + " ", True) is not None
    anonymous = type(meta)(**{**meta.__dict__, "human_model_hash": None})
    with pytest.warns(ModelWarning, match="names no M_H"):
        assert "names no M_H" in check_human_model(anonymous, text, False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_human_model(anonymous, text, False, warn=False) is not None


def test_training_set_hash_depends_on_rows_and_order():
    X, y, groups = synthetic(n_problems=2, per_problem=3)
    h = training_set_hash(X, y, groups)
    assert h == training_set_hash(X.copy(), y.copy(), list(groups))
    assert h != training_set_hash(X[::-1], y[::-1], groups[::-1])
    y2 = y.copy()
    y2[0] += 1e-9
    assert h != training_set_hash(X, y2, groups)
