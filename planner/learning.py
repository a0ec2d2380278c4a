"""Learn the explicability distance function Exp: (dA, dC, dS) -> plan score, and store it honestly.

Model selection (Section 4 of the paper, READING.md "Scores and learning"): Ridge, AdaBoost,
DecisionTree and RandomForest regression, each grid-searched (Ridge's alpha; the trees' count,
depth and minimum samples to split) with `GroupKFold` over problems. For each algorithm we report

- `fit_r2`: R^2 on the training data of the grid search's best parameters refitted on all of it
  (what the paper's Table 2 most likely is), and
- `heldout_r2`: R^2 of out-of-fold predictions, folds held out BY PROBLEM, with the grid search
  nested inside each training fold so the held-out problems never choose the parameters. The
  out-of-fold predictions of all folds are pooled before computing R^2 (per-fold R^2 on a handful
  of plans of one problem is dominated by that problem's own variance; the fold values are kept
  in `heldout_fold_r2` for inspection). The nested search uses `INNER_FOLDS` grouped folds
  (ungrouped folds when a training fold holds a single problem, as with 2 problems: the
  held-out problem still never takes part).

The algorithm kept is the one with the best `heldout_r2` (ties: the order of `ALGORITHMS`). Every
estimator gets `random_state=seed`, the folds are GroupKFold's deterministic split, and
`n_jobs` does not change results, so training is deterministic.

Storage (`save_model`, `load_model`, or `seal_model`/`open_model` for bytes kept elsewhere, e.g. in
a database) goes through `planner.model_store`, which signs what is written and verifies it
before anything is unpickled; this module says what the metadata means: the features version a
model was trained on (another one is refused), the M_H it was trained against
(`check_human_model`), and the library versions (another one only warns).
"""

from __future__ import annotations

import hashlib
import math
import platform
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import ModelError, PlannerError
from planner.model_store import (
    MODEL_FORMAT,
    MODEL_FORMAT_VERSION,
    ModelTargetExists,
    StoredModel,
    check_target,
    read_folder,
    seal,
    verify,
    write_folder,
)

__all__ = [
    "ALGORITHMS",
    "FEATURES_VERSION",
    "FEATURE_COLUMNS",
    "MODEL_FORMAT_VERSION",
    "AlgorithmScore",
    "LearningError",
    "LoadedModel",
    "ModelMetadata",
    "ModelMismatch",
    "ModelTargetExists",
    "ModelVersionWarning",
    "ModelWarning",
    "TrainReport",
    "check_human_model",
    "check_model_target",
    "default_grids",
    "human_model_hash",
    "load_model",
    "make_metadata",
    "open_model",
    "save_model",
    "seal_model",
    "train",
    "training_set_hash",
]

#: The regressors compared, in tie-breaking order.
ALGORITHMS = ("ridge", "adaboost", "decision_tree", "random_forest")
#: The feature columns, in the order models are trained and evaluated on.
FEATURE_COLUMNS = ("action", "causal_link", "state_sequence")
#: Bumped whenever the definition of a feature changes (distances, masking, link extraction,
#: choice of the expected plan): a model trained on other features is refused.
FEATURES_VERSION = 1
#: Folds of the grid search nested inside each held-out fold (grouped by problem too): fewer
#: than the outer k, because it runs k times per algorithm and parameter set.
INNER_FOLDS = 3


class LearningError(PlannerError):
    """Training data that cannot be learned from (too few problems, non-finite values, ...)."""


class ModelWarning(UserWarning):
    """A model used with reduced guarantees (it names no M_H, or a mismatch was allowed)."""


class ModelVersionWarning(UserWarning):
    """A model written by other library versions than the running ones."""


class ModelMismatch(ModelError):
    """A model trained against another M_H than the one given, and the mismatch was not allowed."""

    def __init__(self, trained: str, current: str) -> None:
        super().__init__(f"the model was trained against M_H sha256 {trained[:12]}..., not this M_H "
                         f"(sha256 {current[:12]}...): retrain on features of this M_H, or allow the mismatch")
        self.trained = trained
        self.current = current


# ---------------------------------------------------------------------------------------- training

def default_grids(seed: int = 0) -> dict[str, tuple[Any, dict[str, list[Any]]]]:
    """Each algorithm's estimator (seeded) and parameter grid."""
    from sklearn.ensemble import AdaBoostRegressor, RandomForestRegressor
    from sklearn.linear_model import Ridge
    from sklearn.tree import DecisionTreeRegressor

    return {
        "ridge": (Ridge(random_state=seed), {"alpha": [0.01, 0.1, 1.0, 10.0, 100.0]}),
        "adaboost": (
            AdaBoostRegressor(estimator=DecisionTreeRegressor(random_state=seed), random_state=seed),
            {"n_estimators": [10, 50], "estimator__max_depth": [2, 4],
             "estimator__min_samples_split": [2, 10]}),
        "decision_tree": (DecisionTreeRegressor(random_state=seed),
                          {"max_depth": [2, 3, 4, 6, None], "min_samples_split": [2, 5, 10]}),
        "random_forest": (RandomForestRegressor(random_state=seed),
                          {"n_estimators": [10, 50], "max_depth": [3, None],
                           "min_samples_split": [2, 5, 10]}),
    }


@dataclass(frozen=True)
class AlgorithmScore:
    """One row of the R^2 table."""

    algorithm: str
    fit_r2: float
    heldout_r2: float
    heldout_fold_r2: tuple[float, ...]
    params: dict[str, Any] = field(hash=False)


@dataclass(frozen=True)
class TrainReport:
    """The R^2 table, the algorithm kept and its estimator refitted on all the data."""

    scores: tuple[AlgorithmScore, ...]
    chosen: str
    estimator: Any = field(repr=False, hash=False)
    folds: int
    n_samples: int
    n_groups: int
    seed: int

    def score(self, algorithm: str) -> AlgorithmScore:
        for s in self.scores:
            if s.algorithm == algorithm:
                return s
        raise KeyError(algorithm)


def _check_data(X: Any, y: Any, groups: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    Xa = np.asarray(X, dtype=float)
    ya = np.asarray(y, dtype=float)
    ga = np.asarray([str(g) for g in groups])
    if Xa.ndim != 2 or Xa.shape[1] != len(FEATURE_COLUMNS):
        raise LearningError(f"features must be an (n, {len(FEATURE_COLUMNS)}) array of "
                            f"{', '.join(FEATURE_COLUMNS)}; got shape {Xa.shape}")
    if not (len(Xa) == len(ya) == len(ga)):
        raise LearningError(f"{len(Xa)} feature rows, {len(ya)} scores and {len(ga)} groups: "
                            "they must be equally many")
    if not np.all(np.isfinite(Xa)) or not np.all(np.isfinite(ya)):
        raise LearningError("features and scores must be finite numbers")
    if len(np.unique(ga)) < 2:
        raise LearningError(f"need labelled plans of at least 2 problems to hold problems out, got "
                            f"{len(np.unique(ga))}")
    return Xa, ya, ga


def _grid_search(estimator: Any, grid: dict[str, list[Any]], X: np.ndarray, y: np.ndarray,
                 groups: np.ndarray, folds: int, n_jobs: int | None) -> Any:
    """GridSearchCV grouped by problem; with fewer than 2 problems, a plain (unshuffled) KFold."""
    from sklearn.model_selection import GridSearchCV, GroupKFold, KFold

    n_groups = len(np.unique(groups))
    if n_groups >= 2:
        cv: Any = list(GroupKFold(n_splits=min(folds, n_groups)).split(X, y, groups))
    else:
        cv = list(KFold(n_splits=min(folds, len(X))).split(X, y)) if len(X) >= 2 else None
    if cv is None:
        from sklearn.base import clone
        return clone(estimator).fit(X, y)
    search = GridSearchCV(estimator, grid, scoring="r2", cv=cv, n_jobs=n_jobs, refit=True,
                          error_score="raise")
    search.fit(X, y)
    return search


def train(X: Any, y: Any, groups: Sequence[str], *, folds: int | None = None, seed: int = 0,
          algorithms: Sequence[str] = ALGORITHMS,
          grids: Mapping[str, tuple[Any, dict[str, list[Any]]]] | None = None,
          n_jobs: int | None = None) -> TrainReport:
    """Compare the algorithms on (X, y) grouped by problem; see the module docstring.

    `folds` caps the number of held-out folds (default 5): k = min(folds, #problems).
    `grids` overrides `default_grids(seed)` per algorithm (tests use small grids).
    """
    from sklearn.base import clone
    from sklearn.metrics import r2_score
    from sklearn.model_selection import GroupKFold

    Xa, ya, ga = _check_data(X, y, groups)
    n_groups = len(np.unique(ga))
    wanted = 5 if folds is None else folds
    if wanted < 2:
        raise LearningError(f"folds must be at least 2, got {wanted}")
    k = min(wanted, n_groups)
    table = dict(default_grids(seed))
    table.update(grids or {})
    unknown = [a for a in algorithms if a not in table]
    if unknown or not algorithms:
        raise LearningError(f"unknown algorithm(s) {unknown}; choose from {', '.join(ALGORITHMS)}")
    outer = list(GroupKFold(n_splits=k).split(Xa, ya, ga))
    scores: list[AlgorithmScore] = []
    fitted: dict[str, Any] = {}
    for name in algorithms:
        estimator, grid = table[name]
        oof = np.empty_like(ya)
        fold_r2: list[float] = []
        for train_idx, test_idx in outer:
            model = _grid_search(clone(estimator), grid, Xa[train_idx], ya[train_idx], ga[train_idx],
                                 min(k, INNER_FOLDS), n_jobs)
            pred = model.predict(Xa[test_idx])
            oof[test_idx] = pred
            fold_r2.append(float(r2_score(ya[test_idx], pred)) if len(test_idx) >= 2 else math.nan)
        search = _grid_search(clone(estimator), grid, Xa, ya, ga, k, n_jobs)
        best = getattr(search, "best_estimator_", search)
        params = dict(getattr(search, "best_params_", {}))
        fitted[name] = best
        scores.append(AlgorithmScore(name, float(r2_score(ya, best.predict(Xa))),
                                     float(r2_score(ya, oof)), tuple(fold_r2), _jsonable(params)))
    chosen = max(scores, key=lambda s: (s.heldout_r2, -algorithms.index(s.algorithm))).algorithm
    return TrainReport(tuple(scores), chosen, fitted[chosen], k, len(ya), n_groups, seed)


def _jsonable(params: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in sorted(params.items()):
        if isinstance(value, np.generic):
            value = value.item()
        out[key] = value if value is None or isinstance(value, (int, float, str, bool)) else repr(value)
    return out


# ---------------------------------------------------------------------------------------- hashes

def human_model_hash(text: str) -> str:
    """sha256 of an M_H PDDL text, line endings normalized to "\\n" (the same file checked out on
    Windows and Linux hashes the same)."""
    return hashlib.sha256(text.replace("\r\n", "\n").encode("utf-8")).hexdigest()


def training_set_hash(X: Any, y: Any, groups: Sequence[str]) -> str:
    """sha256 of the training rows in order (order matters: it can change the fitted trees)."""
    h = hashlib.sha256()
    for row, target, group in zip(np.asarray(X, dtype=float), np.asarray(y, dtype=float), groups):
        h.update(("\t".join([str(group), *(repr(float(v)) for v in row), repr(float(target))]) + "\n")
                 .encode("utf-8"))
    return h.hexdigest()


# ---------------------------------------------------------------------------------------- storage

@dataclass(frozen=True)
class ModelMetadata:
    """What `metadata.json` records about a model (besides its digest and signature)."""

    features_version: int
    human_model_hash: str | None
    training_set_hash: str
    algorithm: str
    params: dict[str, Any]
    scores: tuple[AlgorithmScore, ...]
    n_samples: int
    n_groups: int
    folds: int
    seed: int
    versions: dict[str, str]
    created: str
    feature_columns: tuple[str, ...] = FEATURE_COLUMNS
    format_version: int = MODEL_FORMAT_VERSION

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["scores"] = [asdict(s) | {"heldout_fold_r2": list(s.heldout_fold_r2)} for s in self.scores]
        d["feature_columns"] = list(self.feature_columns)
        return {"format": MODEL_FORMAT, **d}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str) -> ModelMetadata:
        try:
            scores = tuple(AlgorithmScore(s["algorithm"], float(s["fit_r2"]), float(s["heldout_r2"]),
                                          tuple(float(v) for v in s["heldout_fold_r2"]), dict(s["params"]))
                           for s in d["scores"])
            return cls(int(d["features_version"]), d["human_model_hash"], str(d["training_set_hash"]),
                       str(d["algorithm"]), dict(d["params"]), scores, int(d["n_samples"]),
                       int(d["n_groups"]), int(d["folds"]), int(d["seed"]), dict(d["versions"]),
                       str(d["created"]), tuple(d["feature_columns"]), int(d["format_version"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelError(f"{source}: malformed model metadata ({exc!r})") from None


def library_versions() -> dict[str, str]:
    import sklearn

    return {"python": platform.python_version(), "sklearn": sklearn.__version__, "numpy": np.__version__}


def make_metadata(report: TrainReport, *, training_hash: str, human_hash: str | None,
                  features_version: int = FEATURES_VERSION) -> ModelMetadata:
    """The metadata of a freshly trained model."""
    chosen = report.score(report.chosen)
    return ModelMetadata(features_version, human_hash, training_hash, report.chosen, chosen.params,
                         report.scores, report.n_samples, report.n_groups, report.folds, report.seed,
                         library_versions(), datetime.now(UTC).isoformat(timespec="seconds"))


def check_model_target(path: str | Path, *, overwrite: bool = False) -> Path:
    """Raise ModelError unless `save_model(path, ..., overwrite=overwrite)` may write there
    (`ModelTargetExists` when only `overwrite` is missing); call it before a long training run,
    so the run is not wasted."""
    return check_target(path, overwrite=overwrite)


def seal_model(estimator: Any, metadata: ModelMetadata, *, key: bytes | None = None) -> StoredModel:
    """The model as signed bytes (`StoredModel.to_bytes()` gives one byte string), e.g. for a
    database row; `open_model` reads it back."""
    return seal(estimator, metadata.to_dict(), key=key)


def save_model(path: str | Path, estimator: Any, metadata: ModelMetadata, *, overwrite: bool = False,
               key: bytes | None = None) -> Path:
    """Write MODEL/ (model.pkl + metadata.json) and return its path.

    An existing non-empty folder is only replaced with `overwrite=True`, and then only if it is
    itself a model folder (nothing else is ever deleted); no half-written model is left behind
    (see `planner.model_store.write_folder`).
    """
    check_target(path, overwrite=overwrite)  # before pickling and signing, which may create the key
    return write_folder(path, seal_model(estimator, metadata, key=key), overwrite=overwrite)


@dataclass(frozen=True)
class LoadedModel:
    """A verified model: the fitted estimator and what its metadata says about it."""

    estimator: Any = field(repr=False)
    metadata: ModelMetadata
    path: Path | None           # the model folder; None for a model opened from bytes

    def predict(self, X: Any) -> np.ndarray:
        """Predicted scores of rows (action, causal_link, state_sequence)."""
        return np.asarray(self.estimator.predict(np.asarray(X, dtype=float).reshape(-1, 3)), dtype=float)


def load_model(path: str | Path, *, key: bytes | None = None) -> LoadedModel:
    """Load a model folder this platform wrote; refuse (ModelError) anything else BEFORE unpickling.

    Checks, in order: the folder and its two files exist; then as `open_model`.
    """
    stored = read_folder(path)
    return open_model(stored, key=key, path=Path(stored.metadata_source).parent)


def open_model(stored: StoredModel, *, key: bytes | None = None, path: Path | None = None) -> LoadedModel:
    """Open a stored model this platform wrote; refuse (ModelError) anything else BEFORE unpickling.

    Checks, in order: the metadata is this format and version; the pickle's sha256 is the
    recorded one; the signature verifies under the platform key (`planner.model_store.verify`).
    A model of another `FEATURES_VERSION` is refused (its inputs would mean something else);
    other library versions only warn (`ModelVersionWarning`).
    """
    verified = verify(stored, key=key)
    metadata = ModelMetadata.from_dict(verified.document, stored.metadata_source)
    if metadata.features_version != FEATURES_VERSION:
        raise ModelError(f"{stored.metadata_source}: trained on features version {metadata.features_version}, "
                         f"this platform computes version {FEATURES_VERSION}: retrain on fresh features")
    _warn_versions(metadata, stored.metadata_source)
    return LoadedModel(verified.unpickle(), metadata, path)


def _warn_versions(metadata: ModelMetadata, source: str) -> None:
    now = library_versions()
    for lib in ("sklearn", "numpy", "python"):
        then = metadata.versions.get(lib)
        if then != now[lib]:
            warnings.warn(f"{source}: model written with {lib} {then}, running {now[lib]}; predictions "
                          "may differ", ModelVersionWarning, stacklevel=3)


def check_human_model(metadata: ModelMetadata, human_text: str, allow_mismatch: bool = False, *,
                      warn: bool = True) -> str | None:
    """Check that a model was trained against this M_H text.

    Raises `ModelMismatch` (a ModelError) on a mismatch unless `allow_mismatch`. Returns None when all is well, else
    the message of the reduced guarantee (model names no M_H, or an allowed mismatch), which is
    also issued as a `ModelWarning` unless `warn=False` (CLIs print it themselves, one line).
    """
    current = human_model_hash(human_text)
    if metadata.human_model_hash is None:
        message = ("the model names no M_H (its features did not record one): it is used with "
                   "whatever M_H you give, unchecked")
    elif metadata.human_model_hash == current:
        return None
    elif not allow_mismatch:
        raise ModelMismatch(metadata.human_model_hash, current)
    else:
        message = (f"using a model trained against M_H sha256 {metadata.human_model_hash[:12]}... with "
                   f"another M_H (sha256 {current[:12]}...), as allowed")
    if warn:
        warnings.warn(message, ModelWarning, stacklevel=2)
    return message
