"""The compiled model predicts exactly what scikit-learn predicts (planner/compiled_model.py)."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.ensemble import AdaBoostRegressor, RandomForestRegressor
from sklearn.linear_model import Ridge
from sklearn.svm import SVR
from sklearn.tree import DecisionTreeRegressor

from planner.compiled_model import compile_model
from planner.errors import ModelError


def _training_set(seed: int = 0, n: int = 160) -> tuple[np.ndarray, np.ndarray]:
    """Distance-like features in [0, 1]^3 with a noisy score, as the learning stage produces."""
    rng = np.random.default_rng(seed)
    X = rng.random((n, 3))
    # Many repeated rationals, as real plan distances are (1 - i/u).
    X[: n // 2] = np.round(X[: n // 2] * 7) / 7
    y = np.clip(1.0 - X.mean(axis=1) + rng.normal(0, 0.1, n), 0, 1)
    return X, y


def _probe(model_X: np.ndarray, thresholds: np.ndarray, seed: int = 1) -> np.ndarray:
    """Thousands of rows: uniform, the training rows, and every threshold with its float neighbours
    (where a float32 cast or a `<` instead of `<=` would send a sample the wrong way)."""
    rng = np.random.default_rng(seed)
    rows = [rng.random((4000, 3)), rng.uniform(-0.5, 1.5, (1000, 3)), model_X]
    if thresholds.size:
        t = thresholds[np.isfinite(thresholds)]
        near = np.concatenate([t, np.nextafter(t, np.inf), np.nextafter(t, -np.inf),
                               t.astype(np.float32).astype(np.float64),
                               np.nextafter(t.astype(np.float32), np.float32(np.inf)).astype(np.float64)])
        cols = rng.choice(near, size=(3000, 3))
        rows.append(cols)
    return np.concatenate(rows)


ESTIMATORS = {
    "ridge": lambda: Ridge(alpha=0.7),
    "tree": lambda: DecisionTreeRegressor(max_depth=6, min_samples_split=4, random_state=0),
    "forest": lambda: RandomForestRegressor(n_estimators=60, max_depth=8, random_state=0),
    "adaboost": lambda: AdaBoostRegressor(n_estimators=40, random_state=0),
    "adaboost-deep": lambda: AdaBoostRegressor(DecisionTreeRegressor(max_depth=5), n_estimators=25,
                                               learning_rate=0.5, loss="square", random_state=3),
}


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_compiled_predictions_equal_sklearn_exactly(name: str) -> None:
    X, y = _training_set()
    est = ESTIMATORS[name]().fit(X, y)
    compiled = compile_model(est)
    probe = _probe(X, compiled.threshold)
    assert probe.shape[0] >= 5000
    expected = est.predict(probe)
    got = compiled.predict(probe)
    assert got.dtype == np.float64
    assert np.array_equal(got, expected), float(np.max(np.abs(got - expected)))


@pytest.mark.parametrize("name", sorted(ESTIMATORS))
def test_small_batches_agree_with_one_big_batch(name: str) -> None:
    """The search evaluates batches of a few children: a row's score must not depend on its batch."""
    X, y = _training_set(seed=5)
    est = ESTIMATORS[name]().fit(X, y)
    compiled = compile_model(est)
    probe = _probe(X, compiled.threshold, seed=9)[:600]
    whole = est.predict(probe)
    pieces = np.concatenate([compiled.predict(probe[i:i + 7]) for i in range(0, len(probe), 7)])
    assert np.array_equal(pieces, whole)
    assert compiled.predict_one(tuple(probe[3])) == whole[3]


def test_nan_follows_the_trees_missing_value_rule() -> None:
    X, y = _training_set(seed=2)
    X[::9, 1] = np.nan  # trained with missing values: each split learns where NaN goes
    est = DecisionTreeRegressor(max_depth=5, random_state=0).fit(X, y)
    probe = _probe(np.nan_to_num(X), compile_model(est).threshold)
    probe[::3, 1] = np.nan
    assert np.array_equal(compile_model(est).predict(probe), est.predict(probe))


def test_forest_kernel_orders_negative_and_zero_features_as_floats() -> None:
    """The forest kernel compares integer keys of the float32 bits, not floats: negative values
    (whose raw bits order backwards), -0.0 against 0.0 and thresholds at or next to zero must
    still go the way scikit-learn's float compare sends them."""
    rng = np.random.default_rng(7)
    X = rng.uniform(-1.0, 1.0, (300, 3))
    X[::3] = np.round(X[::3] * 4) / 4  # repeated values around zero: splits next to 0.0
    X[::5, 0] = -0.0
    X[::7, 1] = np.float32(-1e-38)  # a subnormal float32
    y = X[:, 0] - 0.5 * X[:, 1] + 0.25 * X[:, 2] + rng.normal(0, 0.05, 300)
    est = RandomForestRegressor(n_estimators=20, random_state=0).fit(X, y)
    compiled = compile_model(est)
    t = compiled.threshold[np.isfinite(compiled.threshold)]
    assert (t < 0).any() and (t > 0).any()
    specials = np.array([0.0, -0.0, 1e-45, -1e-45, 1e-38, -1e-38, np.float32(-1e-38)])
    probe = np.concatenate([_probe(X, compiled.threshold, seed=3), rng.choice(specials, size=(500, 3)),
                            rng.choice(np.concatenate([specials, t, -t]), size=(2000, 3))])
    assert np.array_equal(compiled.predict(probe), est.predict(probe))


def test_unsupported_or_unfitted_models_are_refused() -> None:
    X, y = _training_set()
    with pytest.raises(ModelError, match="cannot compile a SVR"):
        compile_model(SVR().fit(X, y))
    with pytest.raises(ModelError, match="not fitted"):
        compile_model(Ridge())
    with pytest.raises(ModelError, match="several targets"):
        compile_model(Ridge().fit(X, np.stack([y, y], axis=1)))


def test_wrong_width_is_a_clear_error() -> None:
    X, y = _training_set()
    compiled = compile_model(Ridge().fit(X, y))
    with pytest.raises(ModelError, match="width 3"):
        compiled.predict(np.zeros((2, 4)))


@pytest.mark.parametrize("name", ["tree", "forest", "adaboost-deep"])
def test_rows_in_one_cell_get_one_prediction(name: str) -> None:
    """The search caches a score per cell (`cell_boundaries`): exact only if every row of a cell
    takes the same branches, including rows a float32 rounding puts on either side of a threshold."""
    from bisect import bisect_left

    X, y = _training_set(seed=4)
    est = ESTIMATORS[name]().fit(X, y)
    compiled = compile_model(est)
    bounds = compiled.cell_boundaries()
    assert bounds is not None and all(len(b) > 0 for b in bounds)
    probe = _probe(X, compiled.threshold, seed=11)
    extra = np.array([[b, b, b] for f in bounds for b in f] + [[np.nextafter(b, 2), b, np.nextafter(b, -2)]
                                                            for f in bounds for b in f])
    probe = np.concatenate([probe, extra])
    predictions = est.predict(probe)
    by_cell: dict[tuple[int, ...], float] = {}
    for row, p in zip(probe.tolist(), predictions.tolist()):
        key = tuple(bisect_left(bounds[f], row[f]) for f in range(3))
        assert by_cell.setdefault(key, p) == p
    assert len(by_cell) > 10


def test_ridge_has_no_cells() -> None:
    X, y = _training_set()
    assert compile_model(Ridge().fit(X, y)).cell_boundaries() is None
