"""Movement-stage classifier (seed 000, §3.2): MI ranking, RBF SVM, plain-JSON model.

The stage ξ ∈ {+1, −1, 0} is split into the motor direction ``s`` (known online
from the current's last reversal, see :mod:`.features`) and a binary question
per direction, *normal movement in direction s (ξ = s) or not yet (backlash)?*
— the question the seed's Table 2 reports per direction (B→N, N→B). Samples
just after a current reversal whose jaw is still engaged on the old side
(ξ = −s: the current flips while the motor decelerates, before it reverses)
count as "not yet normal in s": the play in the new direction is still to be
crossed. One RBF classifier is trained per direction; ξ = s·[normal].

Scalable training. An exact RBF SVC costs O(n²)–O(n³) in the samples, far too
slow for the seed's 200 000 examples on two cores. Two paths are offered:

``method="exact"`` (default)
    StandardScaler → exact RBF SVC on a stratified subsample of at most
    ``max_exact_samples`` (20 000), support vectors kept. The stages are nearly
    separable, so the SVC keeps few support vectors and trains in seconds; the
    rest of the samples add little (see benchmarks/bench_control.py).
``method="nystroem"``
    StandardScaler → Nystroem RBF feature map with ``n_components`` landmarks
    → LinearSVC on all training samples: every sample is used, at a cost
    linear in their number.

In both, the hyper-parameters (C, γ) are searched by 3-fold cross-validation
of an exact SVC on a stratified subsample (``max_search_samples``).

The estimator follows scikit-learn's conventions (``fit(X, y)``,
``predict(X)``, hyper-parameters only in ``__init__``, fitted attributes
ending in ``_``), so it sits in a ``Pipeline`` and under ``cross_val_score``.
The motor direction s is the **last column of X** (:func:`with_direction`),
not a hyper-parameter: it changes from sample to sample, both directions'
classifiers belong in one model, and as a column it travels with its rows
through every split and resampling a scikit-learn tool makes.
:class:`~.features.CurrentFeatures` ``(with_direction=True)`` produces such
an X from the raw drive streams.

Both end in the same form, ``f(z) = Σ_i α_i·exp(−γ‖z − c_i‖²) + b`` on the
standardised features ``z``: for the SVC ``c_i`` are the support vectors and
``α_i`` their dual coefficients; for Nystroem the ``c_i`` are the landmarks and
``α = normalizationᵀ·w``. :class:`StageModel` evaluates that form for one sample
in a few microseconds and is saved as plain JSON with a format version and a
SHA-256 checksum.

Examples
--------
>>> import numpy as np
>>> rng = np.random.default_rng(0)
>>> X = rng.normal(size=(2000, 2)); d = np.where(rng.random(2000) < 0.5, 1, -1)
>>> y = np.where(X[:, 0] ** 2 + X[:, 1] ** 2 < 1.0, 0, d)
>>> Xd = with_direction(X, d)  # the direction is the last column
>>> clf = StageClassifier(feature_names=("a", "b"), features=("a", "b"), max_search_samples=600).fit(Xd, y)
>>> float(np.mean(clf.predict(Xd) == y)) > 0.95
True
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.feature_selection import mutual_info_classif
from sklearn.kernel_approximation import Nystroem
from sklearn.model_selection import GridSearchCV, StratifiedKFold
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC, LinearSVC
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_array, check_is_fitted, check_X_y

from jawgauge.io import InputError, read_json, write_json

__all__ = [
    "MODEL_FORMAT",
    "RbfDecision",
    "StageModel",
    "StageClassifier",
    "with_direction",
    "mutual_information",
    "error_rates",
    "normal_target",
    "save_model",
    "load_model",
]

MODEL_FORMAT = "jawgauge-stage-model/1"
DIRECTIONS = {"positive": 1, "negative": -1}


# ----------------------------------------------------------------- model
@dataclass(frozen=True)
class RbfDecision:
    """``f(x) = Σ α_i·exp(−γ‖(x − mean)/scale − c_i‖²) + b``; f > 0 ⇒ normal movement."""

    mean: np.ndarray
    scale: np.ndarray
    gamma: float
    centers: np.ndarray
    alpha: np.ndarray
    intercept: float

    def __post_init__(self):
        for k in ("mean", "scale", "centers", "alpha"):
            a = np.ascontiguousarray(getattr(self, k), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, k, a)
        # ‖z − c‖² = ‖z‖² − 2 z·c + ‖c‖²: precompute what does not depend on z
        object.__setattr__(self, "_c2", np.einsum("ij,ij->i", self.centers, self.centers))
        object.__setattr__(self, "_ct2", 2.0 * self.centers.T.copy())

    def decision(self, X: np.ndarray, chunk: int = 20000) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        out = np.empty(len(X))
        for a in range(0, len(X), chunk):
            z = (X[a : a + chunk] - self.mean) / self.scale
            d2 = np.einsum("ij,ij->i", z, z)[:, None] - z @ self._ct2 + self._c2
            out[a : a + chunk] = np.exp(-self.gamma * np.maximum(d2, 0.0)) @ self.alpha + self.intercept
        return out

    def decision_one(self, x: np.ndarray) -> float:
        """One sample, for the 1 kHz loop (no chunking, no validation)."""
        z = (x - self.mean) / self.scale
        d2 = (z @ z) - z @ self._ct2 + self._c2
        return float(np.exp(-self.gamma * np.maximum(d2, 0.0)) @ self.alpha) + self.intercept

    def to_dict(self) -> dict:
        return {
            "scaler_mean": self.mean.tolist(),
            "scaler_scale": self.scale.tolist(),
            "gamma": float(self.gamma),
            "centers": self.centers.tolist(),
            "alpha": self.alpha.tolist(),
            "intercept": float(self.intercept),
        }


@dataclass(frozen=True)
class StageModel:
    """A trained stage classifier as plain data.

    ``feature_config`` are the :class:`~.features.FeatureConfig` fields the
    features were computed with; ``features`` the selected feature names (in
    the order the decision functions take them), ``all_features`` the names of
    the full feature rows, ``decisions`` one :class:`RbfDecision` per direction
    (``"positive"``, ``"negative"``).
    """

    feature_config: dict
    all_features: tuple
    features: tuple
    decisions: dict
    method: str
    hyper_parameters: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        idx = np.array([list(self.all_features).index(f) for f in self.features], dtype=np.int64)
        object.__setattr__(self, "_idx", idx)

    def normal(self, F: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """Boolean: normal movement (True) or backlash (False), per sample."""
        F = np.asarray(F, dtype=float)[:, self._idx]
        d = np.asarray(direction)
        out = np.zeros(len(F), dtype=bool)
        # before the first reversal (d = 0) the positive model answers
        for name, sel in (("positive", d >= 0), ("negative", d < 0)):
            if sel.any():
                out[sel] = self.decisions[name].decision(F[sel]) > 0
        return out

    def predict(self, F: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """ξ = s·[normal] with s = direction (0 counted as +1)."""
        s = np.where(np.asarray(direction) >= 0, 1, -1)
        return np.where(self.normal(F, direction), s, 0).astype(np.int64)

    def predict_one(self, row: np.ndarray, direction: int) -> int:
        """ξ for one full feature row (streaming loop)."""
        name = "negative" if direction < 0 else "positive"
        normal = self.decisions[name].decision_one(row[self._idx]) > 0
        return (1 if direction >= 0 else -1) if normal else 0

    def to_dict(self) -> dict:
        body = {
            "format": MODEL_FORMAT,
            "method": self.method,
            "feature_config": dict(self.feature_config),
            "all_features": list(self.all_features),
            "features": list(self.features),
            "hyper_parameters": self.hyper_parameters,
            "decisions": {k: v.to_dict() for k, v in self.decisions.items()},
            "info": self.info,
        }
        return {**body, "checksum": "sha256:" + _digest(body)}


def _digest(body: dict) -> str:
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def save_model(model: StageModel, out_dir) -> Path:
    """Write ``out_dir/model.json`` (plain JSON, whole or not at all)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return write_json(out / "model.json", model.to_dict())


#: how to make a model again, in the library's words; the front door passes its command's (``load_model(path, retrain=...)``)
RETRAIN = "retrain with this version (StageClassifier.fit, then save_model)"


def load_model(path, *, retrain: str = RETRAIN) -> StageModel:
    """Load a model folder (or its ``model.json``), checking format, version and checksum.

    ``retrain`` is the fix the errors give for a model that cannot be used.

    Raises
    ------
    InputError
        If the file is missing, not this format or version, tampered with
        (checksum mismatch) or structurally broken.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "model.json"
    obj = read_json(p)
    fmt = obj.get("format")
    if fmt != MODEL_FORMAT:
        raise InputError(p, f"format is {fmt!r}, not {MODEL_FORMAT!r}", retrain)
    body = {k: v for k, v in obj.items() if k != "checksum"}
    want = obj.get("checksum")
    try:
        got = "sha256:" + _digest(body)
    except (TypeError, ValueError):
        raise InputError(p, "the model holds values JSON cannot represent", retrain) from None
    if want != got:
        raise InputError(p, "checksum mismatch: the model file was changed after training", f"{retrain}, or restore the original file")
    try:
        decisions = {}
        for name in DIRECTIONS:
            d = body["decisions"][name]
            dec = RbfDecision(
                mean=np.asarray(d["scaler_mean"], float),
                scale=np.asarray(d["scaler_scale"], float),
                gamma=float(d["gamma"]),
                centers=np.asarray(d["centers"], float).reshape(-1, len(body["features"])),
                alpha=np.asarray(d["alpha"], float),
                intercept=float(d["intercept"]),
            )
            if not (len(dec.mean) == len(dec.scale) == len(body["features"]) and len(dec.alpha) == len(dec.centers)):
                raise ValueError("array sizes disagree")
            decisions[name] = dec
        return StageModel(
            feature_config=dict(body["feature_config"]),
            all_features=tuple(body["all_features"]),
            features=tuple(body["features"]),
            decisions=decisions,
            method=str(body["method"]),
            hyper_parameters=dict(body.get("hyper_parameters", {})),
            info=dict(body.get("info", {})),
        )
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(p, f"the model is incomplete or malformed ({exc})", retrain) from None


# ---------------------------------------------------------- statistics
def mutual_information(F, y, direction, names, *, max_samples: int = 20000, seed: int = 0) -> list[dict]:
    """Mutual information (nats) of each feature with *normal (ξ = s) vs not*, per direction (Table 1).

    A stratified random subsample of at most ``max_samples`` per direction is
    used (the k-NN estimator is O(n log n) but slow in absolute terms).
    """
    rng = np.random.default_rng(seed)
    F = np.asarray(F, float)
    y = np.asarray(y)
    d = np.asarray(direction)
    table = {n: {} for n in names}
    for name, s in DIRECTIONS.items():
        sel = np.flatnonzero(d == s)
        if len(sel) > max_samples:
            sel = rng.choice(sel, max_samples, replace=False)
        target = (y[sel] == s).astype(int)
        if len(sel) < 10 or len(np.unique(target)) < 2:
            mi = np.full(len(names), np.nan)
        else:
            mi = mutual_info_classif(F[sel], target, random_state=int(rng.integers(2**31 - 1)))
        for n, v in zip(names, mi):
            table[n][name] = float(v)
    return [{"name": n, "mutual_information": table[n]} for n in names]


def normal_target(xi, direction) -> np.ndarray:
    """True where ξ = s (normal movement in the present direction; d = 0 counts as +1)."""
    s = np.where(np.asarray(direction) >= 0, 1, -1)
    return np.asarray(xi) == s


def error_rates(normal_true, normal_pred, direction) -> dict:
    """Table 2: B→N (backlash predicted normal) and N→B shares per direction, fractions 0–1.

    Each rate is the share of that direction's samples of the true class that
    were misclassified (B→N = P(pred normal | true backlash, direction)).
    """
    t = np.asarray(normal_true, bool)
    p = np.asarray(normal_pred, bool)
    d = np.asarray(direction)
    out = {"B->N": {}, "N->B": {}}
    for name, s in DIRECTIONS.items():
        sd = d == s
        b, n = sd & ~t, sd & t
        out["B->N"][name] = float(np.mean(p[b])) if b.any() else float("nan")
        out["N->B"][name] = float(np.mean(~p[n])) if n.any() else float("nan")
    return out


def _stratified_subsample(y, n, rng):
    idx = np.arange(len(y))
    if len(y) <= n:
        return idx
    classes = np.unique(y)
    take = []
    for c in classes:
        ic = idx[y == c]
        k = max(1, int(round(n * len(ic) / len(y))))
        take.append(rng.choice(ic, min(k, len(ic)), replace=False))
    return np.sort(np.concatenate(take))


# ---------------------------------------------------------- estimator
def with_direction(F, direction) -> np.ndarray:
    """The classifier's input X: the feature columns ``F`` followed by the motor direction s (−1/0/+1).

    Examples
    --------
    >>> with_direction(np.zeros((2, 3)), [1, -1]).tolist()
    [[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, -1.0]]
    """
    F = np.asarray(F, dtype=float)
    d = np.asarray(direction, dtype=float)
    if F.ndim != 2 or d.shape != (len(F),):
        raise ValueError("F must be 2-D and direction 1-D with one entry per row of F")
    return np.column_stack([F, d])


class StageClassifier(ClassifierMixin, BaseEstimator):
    """Per-direction RBF classifier of normal movement vs backlash (a scikit-learn estimator).

    ``fit(X, y)`` and ``predict(X)`` take X = the feature columns named by
    ``feature_names`` followed by the motor direction s (−1/0/+1) as the last
    column (:func:`with_direction`); y is ξ ∈ {−1, 0, +1}. Samples with s = 0
    (before the first reversal) are not trained on; they are predicted by the
    positive classifier.

    Parameters
    ----------
    feature_names : names of the feature columns of X (default the seven of
        :data:`.features.FEATURE_NAMES`).
    features : names to use, or ``"auto"``: rank by mutual information and keep
        those with at least ``mi_keep_fraction`` of the best feature's MI.
    method : ``"nystroem"`` or ``"exact"`` (see module docstring).
    n_components : Nystroem landmarks.
    C_grid, gamma_grid : search grid; ``gamma_grid`` is in units of
        1/n_selected_features (standardised features).
    max_search_samples : stratified subsample for the 3-fold CV search (an
        exact RBF SVC, for either method).
    max_iter : LinearSVC iterations (nystroem).
    max_exact_samples : subsample size for ``method="exact"``.
    seed : for subsampling, landmarks and MI.
    feature_config : dict stored in the model (how the features were made).

    Fitted attributes: ``model_`` (:class:`StageModel`), ``mutual_information_``,
    ``selected_``, ``search_`` (best params and CV accuracy per direction),
    ``classes_``, ``n_features_in_``, ``fit_seconds_``.
    """

    def __init__(
        self,
        feature_names=None,
        features="auto",
        method="exact",
        n_components=300,
        C_grid=(1.0, 10.0, 100.0),
        gamma_grid=(0.3, 1.0, 3.0),
        max_search_samples=4000,
        max_exact_samples=20000,
        mi_keep_fraction=0.25,
        mi_samples=20000,
        seed=0,
        feature_config=None,
        max_iter=1000,
    ):
        self.max_iter = max_iter
        self.feature_names = feature_names
        self.features = features
        self.method = method
        self.n_components = n_components
        self.C_grid = C_grid
        self.gamma_grid = gamma_grid
        self.max_search_samples = max_search_samples
        self.max_exact_samples = max_exact_samples
        self.mi_keep_fraction = mi_keep_fraction
        self.mi_samples = mi_samples
        self.seed = seed
        self.feature_config = feature_config

    def _names(self):
        if self.feature_names is not None:
            return tuple(self.feature_names)
        from .features import FEATURE_NAMES

        return FEATURE_NAMES

    def _split_X(self, X, names):
        """Feature columns and direction of a validated X (:func:`~sklearn.utils.check_array`)."""
        if X.shape[1] != len(names) + 1:
            raise ValueError(f"X must have {len(names) + 1} columns: {', '.join(names)}, then the direction (see with_direction)")
        d = X[:, -1]
        if not np.all(np.isin(d, (-1.0, 0.0, 1.0))):
            raise ValueError("the last column of X is the motor direction and must hold -1, 0 or +1")
        # a contiguous copy: the same array the feature extractor gave
        return np.ascontiguousarray(X[:, :-1]), d

    def fit(self, X, y):
        """Fit both directions' classifiers on X (features, then the direction) and the stages y (ξ)."""
        t0 = time.perf_counter()
        names = self._names()
        X, y = check_X_y(X, y, dtype=np.float64)
        check_classification_targets(y)
        if not np.all(np.isin(y, (-1, 0, 1))):
            raise ValueError("y must hold the movement stages ξ: -1, 0 or +1")
        F, d = self._split_X(X, names)
        if self.method not in ("nystroem", "exact"):
            raise ValueError("method must be 'nystroem' or 'exact'")
        rng = np.random.default_rng(self.seed)
        self.mutual_information_ = mutual_information(F, y, d, names, max_samples=self.mi_samples, seed=self.seed)
        if self.features == "auto":
            score = np.array([np.nanmean(list(r["mutual_information"].values())) for r in self.mutual_information_])
            keep = score >= self.mi_keep_fraction * np.nanmax(score)
            selected = tuple(n for n, k in zip(names, keep) if k)
        else:
            selected = tuple(self.features)
            unknown = [f for f in selected if f not in names]
            if unknown:
                raise ValueError(f"unknown features {unknown}; known: {names}")
        self.selected_ = selected
        idx = [names.index(f) for f in selected]
        Fs = F[:, idx]
        decisions, search = {}, {}
        for name, s in DIRECTIONS.items():
            sel = np.flatnonzero(d == s)
            target = (y[sel] == s).astype(int)
            if len(sel) < 20 or len(np.unique(target)) < 2:
                raise ValueError(f"direction {name}: need both backlash and normal samples to train (have {len(sel)} samples)")
            dec, info = self._fit_one(Fs[sel], target, rng)
            decisions[name], search[name] = dec, info
        self.search_ = search
        self.model_ = StageModel(
            feature_config=dict(self.feature_config or {}),
            all_features=names,
            features=selected,
            decisions=decisions,
            method=self.method,
            hyper_parameters={k: v for k, v in search.items()},
            info={"n_train_samples": int(len(F))},
        )
        self.classes_ = np.array([-1, 0, 1])
        self.n_features_in_ = len(names) + 1
        self.fit_seconds_ = time.perf_counter() - t0
        return self

    def _fit_one(self, X, target, rng):
        k = X.shape[1]
        scaler = StandardScaler().fit(X)
        Z = scaler.transform(X)
        sub = _stratified_subsample(target, self.max_search_samples, rng)
        grid = {"C": list(self.C_grid), "gamma": [g / k for g in self.gamma_grid]}
        cv = StratifiedKFold(3, shuffle=True, random_state=int(rng.integers(2**31 - 1)))
        rs = int(rng.integers(2**31 - 1))
        # the (C, γ) search runs an exact RBF SVC on the subsample: on these nearly
        # separable stages it is the fastest learner at a few thousand samples
        gs = GridSearchCV(SVC(kernel="rbf"), grid, cv=cv, n_jobs=1).fit(Z[sub], target[sub])
        C, gamma = gs.best_params_["C"], gs.best_params_["gamma"]
        if self.method == "exact":
            fit_idx = _stratified_subsample(target, self.max_exact_samples, rng)
            svc = SVC(kernel="rbf", C=C, gamma=gamma).fit(Z[fit_idx], target[fit_idx])
            centers, alpha, b = svc.support_vectors_, svc.dual_coef_[0], float(svc.intercept_[0])
            extra = {"n_support": int(len(centers)), "n_fit": int(len(fit_idx))}
        else:
            ny = Nystroem(kernel="rbf", gamma=gamma, n_components=min(self.n_components, len(Z)), random_state=rs).fit(Z)
            lin = LinearSVC(C=C, dual=False, max_iter=self.max_iter).fit(ny.transform(Z), target)
            centers = ny.components_
            alpha = ny.normalization_.T @ lin.coef_[0]
            b = float(lin.intercept_[0])
            extra = {"n_components": int(len(centers)), "n_fit": int(len(Z))}
        dec = RbfDecision(mean=scaler.mean_, scale=scaler.scale_, gamma=float(gamma), centers=centers, alpha=alpha, intercept=b)
        info = {"C": float(C), "gamma": float(gamma), "cv_accuracy": float(gs.best_score_), "search_samples": int(len(sub)), **extra}
        return dec, info

    def predict(self, X):
        """ξ for each row of X (features, then the direction)."""
        check_is_fitted(self, "model_")
        F, d = self._split_X(check_array(X, dtype=np.float64), self._names())
        return self.model_.predict(F, d)
