"""Learned explicability models compiled to flat numpy arrays, evaluated in batch.

Reconciliation search evaluates `Exp` once per generated node. A scikit-learn forest costs about a
millisecond per `predict` call whatever the batch size (input validation, joblib dispatch, one
Python call per tree), so the search never calls scikit-learn: `compile_model` turns a fitted
estimator into arrays once, and `CompiledModel.predict` evaluates a whole batch of feature rows
with a handful of numpy operations.

Exactness, and why it holds (the test compares against scikit-learn on random feature vectors):
- Trees: scikit-learn casts the input to float32 and sends a sample left iff
  `float32(x[f]) <= threshold` (threshold kept in float64; NaN follows `missing_go_to_left`).
  All trees of a model are laid out in one node array whose leaves point to themselves; a
  compiled (numba) descent makes the same float32 cast and the same comparison (the forest
  kernel compares against the largest float32 <= threshold, which decides the same, as
  order-preserving integer keys of the float32 bits: see `_forest_row`), so leaf indices,
  hence leaf values, are identical. Compiled, one row through a 100-tree forest costs
  microseconds, where a vectorised numpy descent costs a fixed ~20 us per tree level and call.
- RandomForest: scikit-learn adds the tree predictions into a zero vector in estimator order and
  divides by the tree count; the kernel adds in the same order and divides once, so the floats
  are identical (for `n_jobs` 1 or None; with several jobs scikit-learn's own order is not fixed).
- AdaBoost.R2: the weighted median of the estimators' predictions, computed by scikit-learn's
  own steps (`argsort`, `cumsum` of the weights, first index reaching half the total weight).
- Ridge: `X @ coef_ + intercept_`, the very expression scikit-learn evaluates.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numba import njit

from planner.errors import ModelError

Kind = Literal["ridge", "tree", "forest", "adaboost"]

#: Trees the forest kernel descends at once, interleaved (`_forest_mean` unrolls exactly 8).
FOREST_BLOCK = 8


#: Intervals of [0, 1] per feature in `CompiledModel.cell_grid_starts`.
CELL_GRID = 4096


@dataclass(frozen=True, eq=False)
class CompiledModel:
    """A fitted regressor as arrays. Build it with `compile_model`; call `predict` on (n, k) rows.

    For tree kinds, `roots[t]` is tree t's root in the shared node arrays; a leaf's `left` and
    `right` are itself, so a descent may run past a leaf without moving.
    """

    kind: Kind
    n_features: int
    coef: np.ndarray = field(default_factory=lambda: np.zeros(0))
    intercept: float = 0.0
    feature: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    threshold: np.ndarray = field(default_factory=lambda: np.zeros(0))
    left: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    right: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    missing_left: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    value: np.ndarray = field(default_factory=lambda: np.zeros(0))
    roots: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    depth: int = 0
    weights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: (nodes, 4) int32 rows (left, right, feature, missing goes left): what a descent reads per
    #: node, packed together so that one cache line serves a step.
    packed: np.ndarray = field(default_factory=lambda: np.zeros((0, 4), dtype=np.int32))
    #: Per block of `FOREST_BLOCK` consecutive trees, the deepest leaf depth among them: how many
    #: steps the interleaved descent takes (a leaf's children are itself, so extra steps stay put).
    block_depth: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: Trees in preorder (left child = node + 1), one int64 per node: low half the order key
    #: (`_order_key`) of the largest float32 <= threshold (-inf at leaves; -0.0 stored as 0.0), high
    #: half `right << compact_shift | feature` (a leaf's right is itself). 8 bytes per node instead of 20 in three arrays: the search
    #: calls the forest between long stretches of Python, so most steps miss the cache and
    #: the bytes a step touches are what it costs.
    compact: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: Leaf values by `compact` node index.
    compact_value: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: Bits of `feature` in a `compact` node's high half (below `right`).
    compact_shift: int = 0

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Predictions for the rows of `X` (shape (n, n_features)), equal to scikit-learn's."""
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise ModelError(f"expected feature rows of width {self.n_features}, got shape {X.shape}")
        if self.kind == "ridge":
            return X @ self.coef + self.intercept
        if self.kind == "forest":
            return self.forest_kernel(np.ascontiguousarray(X))
        leaves = self.tree_predictions(X)
        if self.kind == "tree":
            return leaves[:, 0]
        return _weighted_median(leaves, self.weights)

    def forest_kernel(self, X: np.ndarray) -> np.ndarray:
        """The forest mean of C-contiguous float64 rows, without `predict`'s checks."""
        return _forest_mean(X, *self.forest_arguments())

    def forest_arguments(self) -> tuple:
        """What `forest_evaluator` passes after the rows; made once per caller, not per call."""
        return (self.compact.view(np.int32), self.compact_value, self.threshold, self.value, self.roots,
                self.block_depth, self.compact_shift, self.packed)

    def forest_evaluator(self) -> Callable[[np.ndarray], np.ndarray]:
        """A function of C-contiguous float64 rows giving the forest mean, with the model's
        arrays bound once: the search calls it thousands of times with one or two rows, where
        `predict`'s checks and conversions are a noticeable share of the call."""
        if self.kind != "forest":
            raise ModelError(f"a {self.kind} model has no forest evaluator")
        arguments = self.forest_arguments()
        kernel = _forest_mean

        def evaluate(X: np.ndarray) -> np.ndarray:
            return kernel(X, *arguments)
        return evaluate

    def tree_predictions(self, X: np.ndarray) -> np.ndarray:
        """(n, trees) matrix: each tree's prediction for each row (scikit-learn's float32 descent)."""
        X = np.ascontiguousarray(X, dtype=np.float64)
        return _tree_values(X, self.packed, self.threshold, self.value, self.roots)

    def predict_one(self, x: tuple[float, ...] | list[float]) -> float:
        """One row; for callers outside the hot path (the search batches its calls)."""
        return float(self.predict(np.asarray([x], dtype=np.float64))[0])

    def cell_boundaries(self) -> tuple[tuple[float, ...], ...] | None:
        """Per feature, sorted float64 bounds b such that a tree sends x left iff `x <= b`.

        scikit-learn tests `float32(x) <= t`. With f the largest float32 <= t and m the midpoint
        of f and the next float32 (exact in float64), float32(x) <= f iff x < m, or x == m when
        round-half-to-even keeps f (even mantissa); so b = m for even f and the float64 just
        below m for odd f. Two rows in the same cell (same count of bounds below each
        feature) take the same branch at every node of every tree, hence get the same
        prediction: the search caches scores per cell. None for Ridge (no cells).
        """
        if self.kind == "ridge":
            return None
        cached = self.__dict__.get("_cell_boundaries")
        if cached is None:  # a property of the fitted model: computed once, every search reads it
            cached = self._compute_cell_boundaries()
            object.__setattr__(self, "_cell_boundaries", cached)
        return cached

    def cell_boundary_arrays(self) -> tuple[np.ndarray, ...] | None:
        """`cell_boundaries` as float64 arrays (what the compiled search reads), made once."""
        cached = self.__dict__.get("_cell_boundary_arrays")
        if cached is None:
            bounds = self.cell_boundaries()
            if bounds is None:
                return None
            cached = tuple(np.asarray(b, dtype=np.float64) for b in bounds)
            for b in cached:
                b.flags.writeable = False
            object.__setattr__(self, "_cell_boundary_arrays", cached)
        return cached

    def cell_grid_starts(self) -> tuple[np.ndarray, ...] | None:
        """Per feature, `bisect_left(bounds, g / CELL_GRID)` for g = 0..CELL_GRID: where a search
        for a feature in [0, 1] may start and end (see `planner.compiled_search._cell_index`)."""
        cached = self.__dict__.get("_cell_grid_starts")
        if cached is None:
            bounds = self.cell_boundary_arrays()
            if bounds is None:
                return None
            points = np.arange(CELL_GRID + 1, dtype=np.float64) / CELL_GRID
            cached = tuple(np.searchsorted(b, points, side="left").astype(np.int64) for b in bounds)
            object.__setattr__(self, "_cell_grid_starts", cached)
        return cached

    def _compute_cell_boundaries(self) -> tuple[tuple[float, ...], ...]:
        inner = self.left != np.arange(self.left.size)
        out = []
        for f in range(self.n_features):
            t = np.unique(self.threshold[inner & (self.feature == f)])
            t32 = t.astype(np.float32)
            # largest float32 <= t: the cast rounds to nearest, step down where it rounded up
            up = t32.astype(np.float64) > t
            t32[up] = np.nextafter(t32[up], np.float32(-np.inf))
            nxt = np.nextafter(t32, np.float32(np.inf)).astype(np.float64)
            mid = (t32.astype(np.float64) + nxt) / 2.0
            odd = (t32.view(np.uint32) & 1).astype(bool)
            bound = np.where(odd, np.nextafter(mid, -np.inf), mid)
            out.append(tuple(float(b) for b in np.unique(bound)))
        return tuple(out)


def compile_model(estimator: Any) -> CompiledModel:
    """Compile a fitted Ridge, DecisionTreeRegressor, RandomForestRegressor or AdaBoostRegressor.

    Anything else (another estimator, a pipeline, a multi-output fit) is refused with a
    `ModelError`: a model we cannot reproduce exactly must not silently steer the search.
    """
    from sklearn.ensemble import AdaBoostRegressor, RandomForestRegressor
    from sklearn.linear_model import Ridge
    from sklearn.tree import DecisionTreeRegressor

    name = type(estimator).__name__
    n_features = getattr(estimator, "n_features_in_", None)
    if n_features is None:
        raise ModelError(f"the {name} is not fitted")
    if isinstance(estimator, Ridge):
        coef = np.asarray(estimator.coef_, dtype=np.float64)
        if coef.ndim != 1:
            raise ModelError("a Ridge fitted on several targets cannot score plans (one score per plan)")
        return CompiledModel("ridge", int(n_features), coef=coef.copy(), intercept=float(estimator.intercept_))
    if isinstance(estimator, DecisionTreeRegressor):
        return _compile_trees("tree", [estimator], int(n_features))
    if isinstance(estimator, RandomForestRegressor):
        return _compile_trees("forest", list(estimator.estimators_), int(n_features))
    if isinstance(estimator, AdaBoostRegressor):
        trees = list(estimator.estimators_)
        if not all(isinstance(t, DecisionTreeRegressor) for t in trees):
            raise ModelError("only AdaBoost over decision trees can be compiled")
        weights = np.asarray(estimator.estimator_weights_, dtype=np.float64)[: len(trees)].copy()
        return _compile_trees("adaboost", trees, int(n_features), weights)
    raise ModelError(f"cannot compile a {name}: supported are Ridge, DecisionTreeRegressor, "
                     "RandomForestRegressor and AdaBoostRegressor")


def _compile_trees(kind: Kind, trees: list[Any], n_features: int,
                   weights: np.ndarray | None = None) -> CompiledModel:
    if not trees:
        raise ModelError("the ensemble has no fitted trees")
    features, thresholds, lefts, rights, missing, values, roots = [], [], [], [], [], [], []
    offset = 0
    depth = 0
    depths = []
    for est in trees:
        t = est.tree_
        if t.n_outputs != 1:
            raise ModelError("a tree fitted on several targets cannot score plans (one score per plan)")
        count = t.node_count
        left = t.children_left.astype(np.intp)
        right = t.children_right.astype(np.intp)
        leaf = left == -1
        own = np.arange(count, dtype=np.intp)
        lefts.append(np.where(leaf, own, left) + offset)
        rights.append(np.where(leaf, own, right) + offset)
        features.append(np.where(leaf, 0, t.feature).astype(np.intp))
        thresholds.append(np.where(leaf, np.inf, t.threshold).astype(np.float64))
        mgl = getattr(t, "missing_go_to_left", None)
        missing.append(np.zeros(count, dtype=bool) if mgl is None else np.asarray(mgl, dtype=bool) | leaf)
        values.append(t.value[:, 0, 0].astype(np.float64))
        roots.append(offset)
        offset += count
        depth = max(depth, int(t.max_depth))
        depths.append(int(t.max_depth))
    left, right = np.concatenate(lefts), np.concatenate(rights)
    feature, missing_left = np.concatenate(features), np.concatenate(missing)
    if left.size >= 2**31:
        raise ModelError("the model has too many tree nodes to compile (2^31)")
    packed = np.stack([left, right, feature, missing_left.astype(np.intp)], axis=1).astype(np.int32)
    blocks = len(depths) // FOREST_BLOCK
    block_depth = np.asarray([max(depths[b * FOREST_BLOCK:(b + 1) * FOREST_BLOCK]) for b in range(blocks)],
                             dtype=np.int64)
    shift = max(1, (n_features - 1).bit_length())
    if (left.size << shift) >= 2**31:
        raise ModelError("the model has too many tree nodes to compile")
    threshold = np.concatenate(thresholds)
    compact, compact_value = _compact(left, right, feature, threshold, np.concatenate(values),
                                      np.asarray(roots), shift)
    return CompiledModel(
        kind, n_features, compact=compact, compact_value=compact_value, compact_shift=shift,
        feature=feature, threshold=threshold,
        left=left, right=right, missing_left=missing_left, packed=np.ascontiguousarray(packed),
        block_depth=block_depth,
        value=np.concatenate(values), roots=np.asarray(roots, dtype=np.intp), depth=depth,
        weights=np.zeros(0) if weights is None else weights,
    )


def _compact(left: np.ndarray, right: np.ndarray, feature: np.ndarray, threshold: np.ndarray,
             value: np.ndarray, roots: np.ndarray, shift: int) -> tuple[np.ndarray, np.ndarray]:
    """The `compact` node array and its leaf values (see the field), from the shared arrays.

    A node goes left iff float32(x) <= t, i.e. iff float32(x) <= the largest float32 <= t: the
    comparison is exact in float32. scikit-learn's depth-first builder numbers nodes in
    preorder already; other layouts are renumbered.
    """
    count = left.size
    leaf = left == np.arange(count)
    order = np.arange(count)
    if not np.array_equal(left[~leaf], np.flatnonzero(~leaf) + 1):
        out: list[int] = []
        for r in roots.tolist():
            stack = [r]
            while stack:
                n = stack.pop()
                out.append(n)
                if not leaf[n]:
                    stack.append(int(right[n]))
                    stack.append(int(left[n]))
        order = np.asarray(out, dtype=np.intp)
    new = np.empty(count, dtype=np.intp)
    new[order] = np.arange(count)
    t = threshold[order]
    t32 = t.astype(np.float32)
    up = t32.astype(np.float64) > t
    t32[up] = np.nextafter(t32[up], np.float32(-np.inf))
    is_leaf = leaf[order]
    t32[is_leaf] = -np.inf  # no finite x is <= -inf: a leaf always steps "right", to itself
    t32[t32 == 0] = 0.0  # -0.0 -> 0.0: same float, and the key order below needs one zero
    nxt = np.where(is_leaf, np.arange(count), new[right[order]])
    high = (nxt.astype(np.int64) << shift) | np.where(is_leaf, 0, feature[order]).astype(np.int64)
    bits = t32.view(np.int32).astype(np.int64)
    keys = (bits ^ ((bits >> 31) & 0x7FFF_FFFF)).astype(np.int32)  # `_order_key`, vectorised
    compact = (high << 32) | keys.view(np.uint32).astype(np.int64)
    return np.ascontiguousarray(compact), np.ascontiguousarray(value[order])


@njit(cache=True, inline="always")
def _leaf(x, node, packed, threshold):  # pragma: no cover - compiled
    """Descend one tree from `node` as scikit-learn does: float32(x[f]) <= threshold goes left
    (NaN: where the split sends missing values)."""
    while packed[node, 0] != node:
        v = np.float32(x[packed[node, 2]])
        if np.isnan(v):
            node = packed[node, 0] if packed[node, 3] else packed[node, 1]
        elif v <= threshold[node]:
            node = packed[node, 0]
        else:
            node = packed[node, 1]
    return node


@njit(cache=True)
def _tree_values(X, packed, threshold, value, roots):  # pragma: no cover - compiled
    out = np.empty((X.shape[0], roots.shape[0]))
    for i in range(X.shape[0]):
        for t in range(roots.shape[0]):
            out[i, t] = value[_leaf(X[i], roots[t], packed, threshold)]
    return out


@njit(cache=True, inline="always")
def _order_key(v):  # pragma: no cover - compiled
    """An int64 that orders as the float32 `v` does (not NaN): its bits, negatives' magnitude bits
    flipped. -0.0 gets -1, below 0.0's 0 and above every negative float's key; thresholds
    never hold -0.0 (`_compact`), so -0.0 and 0.0 compare alike against every threshold."""
    bits = np.int64(np.float32(v).view(np.int32))
    return bits ^ ((bits >> 31) & 0x7FFF_FFFF)


@njit(cache=True, inline="always")
def _step(node, keys, nodes, shift):  # pragma: no cover - compiled
    """One branch-free descent step in `compact` nodes: right iff key(float32(x[f])) > key(t32),
    else node + 1.

    The comparison is the sign of a difference of keys, as a mask, not a float compare: LLVM
    turns a select on a compare of loaded values into a branch (it expects the loads to be slow),
    and a branch on a tree's split mispredicts about every other step (perf: 3.5x the time).
    Keys are int32 values held in int64, so the difference cannot overflow."""
    link = np.int64(nodes[2 * node + 1])
    mask = (np.int64(nodes[2 * node]) - keys[link & ((1 << shift) - 1)]) >> 63
    return node + 1 + (((link >> shift) - node - 1) & mask)


@njit(cache=True)
def _forest_mean(X, nodes, compact_value, threshold, value, roots, block_depth, shift,
                 packed):  # pragma: no cover - compiled
    """scikit-learn's forest mean: a zero, plus each tree's prediction in estimator order, / count.

    Eight consecutive trees are descended at once, each step branch-free, for the block's
    deepest leaf's number of steps: the eight descents are independent, so the CPU overlaps
    their loads instead of waiting on one chain of dependent loads and mispredicted branches.
    A leaf steps to itself, so a descent that reached its leaf stays there. `nodes` is the
    int32 view of `compact` (a node's two halves share a cache line). Each row's features are
    cast to float32 once, as scikit-learn casts its input, and the leaf values are added in
    estimator order, so the sum is the same float. Rows with a NaN or an infinity take the
    one-tree-at-a-time `_leaf` path on the float64 thresholds, which follows `missing_go_to_left`.
    """
    out = np.empty(X.shape[0])
    keys = np.empty(X.shape[1], dtype=np.int64)
    for i in range(X.shape[0]):
        out[i] = _forest_row(X[i], keys, nodes, compact_value, threshold, value, roots, block_depth, shift,
                             packed)
    return out


@njit(cache=True, inline="always")
def _forest_row(row, keys, nodes, compact_value, threshold, value, roots, block_depth, shift,
                packed):  # pragma: no cover - compiled
    """`_forest_mean` of one float64 row, `keys` an int64 scratch row of the same width (the
    float32 features' order keys): what the compiled search calls (it allocates nothing, so the
    search's kernel runs without numba's reference counting)."""
    n_trees = roots.shape[0]
    blocks = block_depth.shape[0]
    finite = True
    for f in range(row.shape[0]):
        v = np.float32(row[f])
        finite &= np.isfinite(v)
        keys[f] = _order_key(v)
    total = 0.0
    if not finite:
        for t in range(n_trees):
            total += value[_leaf(row, roots[t], packed, threshold)]
        return total / n_trees
    for b in range(blocks):
        t = 8 * b
        n0 = roots[t]
        n1 = roots[t + 1]
        n2 = roots[t + 2]
        n3 = roots[t + 3]
        n4 = roots[t + 4]
        n5 = roots[t + 5]
        n6 = roots[t + 6]
        n7 = roots[t + 7]
        for _ in range(block_depth[b]):
            n0 = _step(n0, keys, nodes, shift)
            n1 = _step(n1, keys, nodes, shift)
            n2 = _step(n2, keys, nodes, shift)
            n3 = _step(n3, keys, nodes, shift)
            n4 = _step(n4, keys, nodes, shift)
            n5 = _step(n5, keys, nodes, shift)
            n6 = _step(n6, keys, nodes, shift)
            n7 = _step(n7, keys, nodes, shift)
        total += compact_value[n0]
        total += compact_value[n1]
        total += compact_value[n2]
        total += compact_value[n3]
        total += compact_value[n4]
        total += compact_value[n5]
        total += compact_value[n6]
        total += compact_value[n7]
    for t in range(8 * blocks, n_trees):
        n = roots[t]
        while (nodes[2 * n + 1] >> shift) != n:
            n = _step(n, keys, nodes, shift)
        total += compact_value[n]
    return total / n_trees


def _weighted_median(predictions: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """AdaBoost.R2's prediction: scikit-learn's `_get_median_predict`, step for step."""
    sorted_idx = np.argsort(predictions, axis=1)
    weight_cdf = np.cumsum(weights[sorted_idx], axis=1)
    median_or_above = weight_cdf >= 0.5 * weight_cdf[:, -1][:, np.newaxis]
    median_idx = median_or_above.argmax(axis=1)
    rows = np.arange(predictions.shape[0])
    return predictions[rows, sorted_idx[rows, median_idx]]
