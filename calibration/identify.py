"""Identification of seed 001's wire model from a poses table, knowing what can be identified.

Three parts:

* :func:`identifiability`: the Jacobian of the motor angles with respect to the
  19 parameters at the data (per relative change, ∂θd/∂ln p), its singular
  values and numerical rank, the null directions in words (a parameter the
  poses never exercise; a scale invariance of :func:`~jawgauge.control.wire.ratio_groups`;
  whatever else the poses leave open), and a gauge: one parameter per null
  direction held at its nominal value (the largest of a ratio group: D, R).
* two fits: :class:`ParticleSwarm`, seed 001's PSO exactly as its Table 4
  (w = 0.5, c1 = c2 = 2, 100 particles, 19 dimensions, 160 iterations, fitness
  Eq. 13), vectorised over the swarm; and Levenberg–Marquardt
  (``scipy.optimize.least_squares``) on the parameters the gauge leaves free,
  from the nominal model or from the swarm's best, weighted for noise in the
  joint angles (:func:`whitening`: generalised least squares).
* :class:`WireIdentifier`, a scikit-learn style estimator (``fit`` on joint and
  motor angles, ``predict`` motor angles) that runs them and keeps the
  covariance at the noise level the residuals show; :func:`identify` turns a
  poses table into the contract's ``identification.json`` content.

Examples
--------
>>> from jawgauge.control.wire import WireModel, protocol_joint_angles_deg
>>> true = WireModel.from_dict({n: v + 0.1 for n, v in WireModel.nominal().to_dict().items()})
>>> q = protocol_joint_angles_deg()
>>> est = WireIdentifier(method="lm").fit(q, true.motor_angles_deg(q))
>>> est.rank_, sorted(est.gauge_)
(17, ['D', 'R'])
>>> bool(np.abs(est.predict(q) - true.motor_angles_deg(q)).max() < 1e-9)
True
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.linalg import qr
from scipy.optimize import least_squares

from jawgauge.control.wire import (
    N_JOINTS,
    PARAMETER_NAMES,
    WireModel,
    motor_angles_deg,
    parameter_jacobian,
    ratio_groups,
)
from jawgauge.io import InputError
from jawgauge.report import JsonReport

__all__ = [
    "Identifiability",
    "identifiability",
    "gauge_transport",
    "pso_fitness",
    "ParticleSwarm",
    "WireIdentifier",
    "identify",
    "Identification",
    "FORMAT",
    "whitening",
]

FORMAT = "jawgauge-identification/1"
_P = len(PARAMETER_NAMES)
_INDEX = {n: k for k, n in enumerate(PARAMETER_NAMES)}


# ------------------------------------------------------------------ identifiability
@dataclass(frozen=True)
class Identifiability:
    """What a set of poses can tell about the 19 parameters.

    ``singular_values`` of the relative Jacobian (largest first), ``rank``,
    ``gauge`` the parameters held at nominal (one per null direction),
    ``identifiable`` per parameter (False for the gauge), ``null_directions``
    in words, ``groups`` the ratio groups found (names, gauge member),
    ``warnings`` on a table too small or too narrow.
    """

    rank: int
    singular_values: np.ndarray
    gauge: tuple
    identifiable: np.ndarray
    null_directions: tuple
    groups: tuple
    warnings: tuple = ()


def _joint_of(name: str) -> tuple:
    """The joints whose motion a parameter needs to show: h_ij joint i; r any of 2–6; d, D joint 1; R any of 2–6."""
    if name in ("d", "D"):
        return (1,)
    if name in ("R", "r"):
        return (2, 3, 4, 5, 6)
    digits = name[1:]
    return (int(digits[0]),)


def identifiability(joint_deg, params, *, rtol: float = 1e-9, min_travel_deg: float = 2.0) -> Identifiability:
    """Rank, null directions and a gauge of the wire model at the poses ``joint_deg``.

    Parameters
    ----------
    joint_deg : (N, 6) array
    params : the parameter vector (or mapping) at which to take the Jacobian
    rtol : singular values below ``rtol`` × the largest count as zero
    min_travel_deg : a joint whose angles span less than this counts as never
        moving (its measured angle at rest is only noise), and the parameters
        that need it as having no effect

    Notes
    -----
    The null directions are found in three kinds, in this order: a parameter
    whose column is zero (the poses never move the joint it needs); a ratio
    group of :func:`~jawgauge.control.wire.ratio_groups` whose common scaling
    (over its members that do act) is in the null space; and the rest of the
    null space, which only a richer table resolves. Each gets one gauge
    parameter held at its nominal value: the zero-column parameter itself, the
    group's largest member, and for the rest the parameters a pivoted QR of
    the remaining null vectors picks.

    Examples
    --------
    >>> from jawgauge.control.wire import TABLE5_NOMINAL_MM, protocol_joint_angles_deg
    >>> ident = identifiability(protocol_joint_angles_deg(), TABLE5_NOMINAL_MM)
    >>> ident.rank, ident.gauge
    (17, ('D', 'R'))
    >>> print(ident.null_directions[0])
    d and D enter only as d/D (θd1 = (d/D)·θ1): D is held at its nominal value
    """
    p = WireModel.from_dict(params).vector if isinstance(params, dict) else np.asarray(params, float)
    q = np.atleast_2d(np.asarray(joint_deg, float))
    moved = np.ptp(q, axis=0) >= min_travel_deg if len(q) else np.zeros(N_JOINTS, bool)
    # a joint that never moves contributes only its noise: taken at rest, its parameters drop out exactly
    J = parameter_jacobian(np.where(moved, q, 0.0), p).reshape(-1, _P) * p
    sv = np.zeros(_P)
    s = np.linalg.svd(J, compute_uv=False)
    sv[: len(s)] = s
    top = sv[0] if sv[0] > 0 else 1.0
    rank = int(np.count_nonzero(sv > rtol * top))
    col = np.linalg.norm(J, axis=0)
    dead = col <= rtol * top
    words, gauge, groups, warnings = [], [], [], []
    for k in np.flatnonzero(dead):
        name = PARAMETER_NAMES[k]
        still = [j for j in _joint_of(name) if not moved[j - 1]]
        why = f"joint {still[0]} never moves in the table" if len(still) == 1 else f"joints {', '.join(map(str, still))} never move in the table"
        words.append(f"{name} has no effect on these motor angles ({why}): held at its nominal value")
        gauge.append(name)
    for members, text in ratio_groups():
        acting = [m for m in members if not dead[_INDEX[m]]]
        if len(acting) < 2:
            continue
        v = np.zeros(_P)
        v[[_INDEX[m] for m in acting]] = 1.0
        if np.linalg.norm(J @ v) <= 1e3 * rtol * top * math.sqrt(len(acting)):
            keep = max(acting, key=lambda m: p[_INDEX[m]])
            words.append(f"{text}: {keep} is held at its nominal value")
            gauge.append(keep)
            groups.append((tuple(acting), keep))
    fixed = np.zeros(_P, bool)
    fixed[[_INDEX[g] for g in gauge]] = True
    extra = (_P - rank) - len(gauge)
    if extra > 0:
        picked = _pivot_gauge(J, fixed, extra)
        gauge += picked
        fixed[[_INDEX[g] for g in picked]] = True
        words.append(f"{extra} further combination(s) of the parameters are not determined by these poses "
                     f"(too few or too alike): {', '.join(picked)} held at nominal")
        warnings.append(f"the table is too small or too narrow: {extra} combination(s) beyond the model's own ratios are undetermined")
    n_res = J.shape[0]
    if n_res < rank + 1:
        warnings.append(f"only {n_res} motor angles for {rank} identifiable combinations: no residual is left to estimate the noise")
    for j in range(N_JOINTS):
        if not moved[j]:
            warnings.append(f"joint {j + 1} never moves in the table (its angles span less than {min_travel_deg:g} deg): "
                            "the parameters it carries cannot be identified")
    return Identifiability(rank, sv, tuple(gauge), ~fixed, tuple(words), tuple(groups), tuple(warnings))


def _pivot_gauge(J, fixed, extra: int) -> list:
    """Parameters to hold so that the free columns of ``J`` lose no more rank: pivoted QR of the null space left."""
    free = np.flatnonzero(~fixed)
    _, s, vt = np.linalg.svd(J[:, free], full_matrices=True)
    null = vt[len(free) - extra:].T  # (n_free, extra): the smallest singular directions
    _, _, piv = qr(null.T, pivoting=True)
    return [PARAMETER_NAMES[free[k]] for k in piv[:extra]]


def gauge_transport(params, ident: Identifiability, nominal) -> np.ndarray:
    """Move ``params`` along the null directions onto the gauge, without changing a single motor angle.

    A ratio group is scaled so that its gauge member takes its nominal value
    (exact: the model is invariant under the scaling); a parameter without
    effect takes its nominal value. Other null directions are left as they are.

    Examples
    --------
    >>> from jawgauge.control.wire import TABLE5_NOMINAL_MM, protocol_joint_angles_deg
    >>> nom = WireModel.nominal().vector
    >>> ident = identifiability(protocol_joint_angles_deg(), nom)
    >>> moved = gauge_transport(nom * 1.05, ident, nom)
    >>> bool(np.allclose(moved, nom))
    True
    """
    x = np.array(params, float)
    nom = np.asarray(nominal, float)
    for members, keep in ident.groups:
        idx = [_INDEX[m] for m in members]
        x[idx] *= nom[_INDEX[keep]] / x[_INDEX[keep]]
    grouped = {k for g, _ in ident.groups for k in g}
    for g in ident.gauge:
        if g not in grouped:
            x[_INDEX[g]] = nom[_INDEX[g]]
    return x


# ------------------------------------------------------------------ PSO (seed Table 4)
def pso_fitness(motor_pred_deg, motor_deg) -> np.ndarray:
    """Seed Eq. 13: Σ over the six motors of |θd_model − θd_measured|, averaged over the poses (deg).

    The paper sums over the motors and does not say how poses are combined;
    the mean keeps the value independent of the table's length. Works on a
    swarm's predictions ``(P, N, 6)`` → ``(P,)``.
    """
    return np.abs(np.asarray(motor_pred_deg) - motor_deg).sum(axis=-1).mean(axis=-1)


@dataclass
class ParticleSwarm:
    """Seed 001's particle swarm (§2.3, Table 4) over the 19 parameter errors.

    Velocity ``v ← w·v + c1·r1·(pbest − x) + c2·r2·(gbest − x)``, position
    ``x ← x + v`` (Eq. 8–11), the fitness of :func:`pso_fitness`. The swarm
    starts uniform in ``nominal ± search_mm`` (the paper gives no bounds),
    positions stay in that box and velocities within ``velocity_share`` of its
    width. ``r1``, ``r2``: None draws them uniform in [0, 1) per particle and
    dimension at every step (Eq. 11's text); Table 4 lists 0.8 and 0.6, which
    can be passed to use those fixed values.

    Parameters
    ----------
    inertia, cognitive, social : w, c1, c2 (Table 4: 0.5, 2, 2)
    n_particles, n_iterations : N and n (Table 4: 100, 160)
    search_mm : half-width of the search box about the nominal values
    random_state : int or numpy.random.Generator

    Attributes
    ----------
    params_ : (19,) best parameters found; ``errors_ = params_ - nominal``
    fitness_ : its fitness (deg); ``history_`` the best fitness per iteration
    n_evaluations_ : model evaluations of the whole table (particles × (iterations + 1))
    seconds_ : wall time of :meth:`fit`
    """

    inertia: float = 0.5
    cognitive: float = 2.0
    social: float = 2.0
    n_particles: int = 100
    n_iterations: int = 160
    search_mm: float = 0.3
    velocity_share: float = 0.2
    r1: float | None = None
    r2: float | None = None
    random_state: object = 0
    params_: np.ndarray = field(default=None, init=False, repr=False)

    def fit(self, joint_deg, motor_deg, nominal):
        rng = np.random.default_rng(self.random_state)
        nom = np.asarray(nominal, float)
        lo, hi = nom - self.search_mm, nom + self.search_mm
        lo = np.maximum(lo, 1e-3)  # lengths stay positive
        vmax = self.velocity_share * (hi - lo)
        q, m = np.asarray(joint_deg, float), np.asarray(motor_deg, float)
        t0 = time.perf_counter()
        x = rng.uniform(lo, hi, (self.n_particles, _P))
        v = rng.uniform(-vmax, vmax, x.shape) * 0.1
        f = pso_fitness(motor_angles_deg(q, x), m)
        pbest, pbest_f = x.copy(), f.copy()
        g = int(np.argmin(f))
        history = [float(f[g])]
        for _ in range(self.n_iterations):
            r1 = rng.random(x.shape) if self.r1 is None else self.r1
            r2 = rng.random(x.shape) if self.r2 is None else self.r2
            v = self.inertia * v + self.cognitive * r1 * (pbest - x) + self.social * r2 * (pbest[g] - x)
            v = np.clip(v, -vmax, vmax)
            x = np.clip(x + v, lo, hi)
            f = pso_fitness(motor_angles_deg(q, x), m)
            better = f < pbest_f
            pbest[better], pbest_f[better] = x[better], f[better]
            g = int(np.argmin(pbest_f))
            history.append(float(pbest_f[g]))
        self.params_ = pbest[g].copy()
        self.errors_ = self.params_ - nom
        self.fitness_ = float(pbest_f[g])
        self.history_ = np.array(history)
        self.n_evaluations_ = self.n_particles * (self.n_iterations + 1)
        self.seconds_ = time.perf_counter() - t0
        return self

    def predict(self, joint_deg):
        return motor_angles_deg(joint_deg, self.params_)


# ------------------------------------------------------------------ LM and the estimator
def whitening(joint_deg, params, joint_sigma_deg=None, *, motor_sigma_deg: float = 0.0) -> np.ndarray:
    """Per pose, ``W`` with ``W Σ Wᵀ = I`` for the motor-space error covariance of noisy joint angles: ``(N, 6, 6)``.

    The joints carry the noise (a camera measures them; encoders are fine):
    an error δθ reaches the motors as ``Jq·δθ`` (:func:`~jawgauge.control.wire.joint_jacobian`),
    so a pose's six residuals are correlated (a proximal joint's error shows in
    every distal wire) and of unequal size. ``Σ = Jq·diag(σθ²)·Jqᵀ + σm²·I``;
    without ``joint_sigma_deg`` the joints weigh alike (σθ = 1, the scale then
    comes from the residuals), ``motor_sigma_deg`` adds the encoders' share (a
    tiny ridge keeps Σ invertible).
    """
    from jawgauge.control.wire import joint_jacobian

    q = np.atleast_2d(np.asarray(joint_deg, float))
    Jq = joint_jacobian(q, params)
    var = np.ones_like(q) if joint_sigma_deg is None else np.maximum(np.asarray(joint_sigma_deg, float), 1e-9) ** 2
    cov = np.einsum("nji,ni,nki->njk", Jq, var, Jq)
    ridge = motor_sigma_deg**2 + 1e-6 * np.trace(cov, axis1=1, axis2=2).mean() / N_JOINTS
    cov += ridge * np.eye(N_JOINTS)
    L = np.linalg.cholesky(cov)
    return np.linalg.inv(L)


def _lm(q, m, nominal, free, start, basis=None, white=None):
    """Levenberg–Marquardt on the free parameters (and the coefficients of ``basis``, (N, 6, K)), from ``start``;
    residuals whitened by ``white`` (N, 6, 6) when given (generalised least squares)."""
    nom = np.asarray(nominal, float)
    full = np.array(start, float)
    k = 0 if basis is None else basis.shape[-1]
    W = np.broadcast_to(np.eye(N_JOINTS), (len(q), N_JOINTS, N_JOINTS)) if white is None else white
    Wb = None if basis is None else W @ basis

    def unpack(z):
        p = full.copy()
        p[free] = z[: free.sum()]
        return p, z[free.sum():]

    def resid(z):
        p, a = unpack(z)
        r = motor_angles_deg(q, p) - m
        if k:
            r = r + basis @ a
        return np.einsum("njk,nk->nj", W, r).ravel()

    def jac(z):
        p, _ = unpack(z)
        J = W @ parameter_jacobian(q, p)[:, :, free]
        J = J.reshape(-1, free.sum())
        return np.hstack([J, Wb.reshape(-1, k)]) if k else J

    z0 = np.concatenate([full[free], np.zeros(k)])
    scale = np.concatenate([nom[free], np.ones(k)])
    t0 = time.perf_counter()
    sol = least_squares(resid, z0, jac=jac, method="lm", x_scale=scale, xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    p, a = unpack(sol.x)
    return p, a, sol, time.perf_counter() - t0


@dataclass
class WireIdentifier:
    """Identify the wire model from joint and motor angles (scikit-learn style).

    Parameters
    ----------
    method : {"lm", "pso", "both"}
        ``lm``: Levenberg–Marquardt from the nominal model; ``pso``: the swarm
        (:class:`ParticleSwarm`); ``both``: the swarm, then LM from its best.
    nominal : WireModel, optional
        Default seed Table 5's theoretical values.
    pso : ParticleSwarm, optional
        The swarm's settings (default Table 4).
    random_state : int or Generator, for the swarm.
    rtol : rank tolerance of :func:`identifiability`.

    Attributes
    ----------
    params_ : (19,) identified parameters in the gauge (they reproduce the
        motor angles whatever gauge is chosen)
    rank_, gauge_, identifiability_ : see :func:`identifiability`
    sigma_ : (19,) 1-σ (mm) of the free parameters, NaN for the gauge
    cov_ : (19, 19) covariance (zero rows/columns for the gauge)
    noise_deg_ : the motor-angle noise the residuals show (RMS with n − p degrees of freedom)
    noise_scale_ : the whitened residuals' scale: the joint noise in degrees when
        the joints weigh alike, the factor on the given joint sigmas otherwise
    methods_ : per method run, its own result (fitness, errors, time, evaluations)
    coef_ : coefficients of the extra ``basis`` given to :meth:`fit` (empty without)
    """

    method: str = "lm"
    nominal: WireModel | None = None
    pso: ParticleSwarm | None = None
    random_state: object = 0
    rtol: float = 1e-9

    def fit(self, joint_deg, motor_deg, basis=None, joint_sigma_deg=None):
        """Identify from joint angles ``(N, 6)`` and motor angles ``(N, 6)``.

        ``basis`` ``(N, 6, K)``: extra linear terms fitted with the model (an
        effect of :mod:`jawgauge.calibration.arm_discrepancy`);
        ``joint_sigma_deg`` ``(N, 6)``: the joints' relative 1-σ (default equal),
        for the weights of :func:`whitening`.
        """
        if self.method not in ("lm", "pso", "both"):
            raise ValueError(f"method must be 'lm', 'pso' or 'both', got {self.method!r}")
        q, m = np.atleast_2d(np.asarray(joint_deg, float)), np.atleast_2d(np.asarray(motor_deg, float))
        nom = (self.nominal or WireModel.nominal()).vector
        ident = identifiability(q, nom, rtol=self.rtol)
        free = ident.identifiable.copy()
        self.identifiability_, self.rank_, self.gauge_ = ident, ident.rank, ident.gauge
        self.methods_ = {}
        start = nom
        white = whitening(q, nom, joint_sigma_deg)
        if self.method in ("pso", "both"):
            swarm = replace(self.pso, random_state=self.random_state) if self.pso else ParticleSwarm(random_state=self.random_state)
            swarm.fit(q, m, nom)
            start = gauge_transport(swarm.params_, ident, nom)
            self.methods_["pso"] = {"fitness_deg": swarm.fitness_, "raw_mm": dict(zip(PARAMETER_NAMES, swarm.params_.tolist())),
                                    "identified_mm": dict(zip(PARAMETER_NAMES, start.tolist())),
                                    "motor_rms_deg": rms(motor_angles_deg(q, swarm.params_) - m),
                                    "seconds": swarm.seconds_, "evaluations": swarm.n_evaluations_, "history": swarm.history_}
            params, coef = start, np.zeros(0 if basis is None else basis.shape[-1])
        if self.method in ("lm", "both"):
            params, coef, sol, secs = _lm(q, m, nom, free, start, basis, white)
            self.methods_["lm"] = {"fitness_deg": float(pso_fitness(motor_angles_deg(q, params) + (0 if basis is None else basis @ coef), m)),
                                   "identified_mm": dict(zip(PARAMETER_NAMES, params.tolist())),
                                   "motor_rms_deg": rms(motor_angles_deg(q, params) + (0 if basis is None else basis @ coef) - m), "seconds": secs, "evaluations": int(sol.nfev),
                                   "start": "pso" if self.method == "both" else "nominal"}
        self.params_, self.coef_ = params, coef
        self._covariance(q, m, free, basis, white)
        return self

    def _covariance(self, q, m, free, basis, white):
        """Covariance of the free parameters at the noise level of the whitened residuals (s² = RSS/(n − p))."""
        raw = self.predict(q, basis) - m
        r = np.einsum("njk,nk->nj", white, raw).ravel()
        J = white @ parameter_jacobian(q, self.params_)[:, :, free]
        J = J.reshape(-1, free.sum())
        if basis is not None:
            J = np.hstack([J, (white @ basis).reshape(-1, basis.shape[-1])])
        dof = len(r) - J.shape[1]
        scale2 = float(r @ r / dof) if dof > 0 else float("nan")
        self.noise_deg_ = rms(raw) * math.sqrt(len(r) / dof) if dof > 0 else float("nan")
        self.noise_scale_ = math.sqrt(scale2) if dof > 0 else float("nan")
        cov_free = np.linalg.pinv(J.T @ J) * scale2
        n_free = int(free.sum())
        cov = np.zeros((_P, _P))
        cov[np.ix_(free, free)] = cov_free[:n_free, :n_free]
        self.cov_ = cov
        self.coef_cov_ = cov_free[n_free:, n_free:]
        self.sigma_ = np.where(free, np.sqrt(np.clip(np.diag(cov), 0, None)), np.nan)

    def predict(self, joint_deg, basis=None):
        out = motor_angles_deg(joint_deg, self.params_)
        if basis is not None and len(self.coef_):
            out = out + basis @ self.coef_
        return out

    def combinations(self) -> list:
        """The identifiable combinations: each ratio group's members over its gauge member, with their 1-σ.

        With the gauge member held fixed, σ(m/g) = σ(m)/g exactly: gauge-free numbers.
        """
        nom = (self.nominal or WireModel.nominal()).vector
        out = []
        for members, keep in self.identifiability_.groups:
            g = _INDEX[keep]
            for name in members:
                if name == keep:
                    continue
                k = _INDEX[name]
                if not self.identifiability_.identifiable[k]:
                    continue
                out.append({"expression": f"{name}/{keep}", "nominal": nom[k] / nom[g], "identified": self.params_[k] / self.params_[g],
                            "sigma": float(self.sigma_[k] / self.params_[g]) if np.isfinite(self.sigma_[k]) else None})
        return out


def rms(r) -> float:
    """RMS of all entries (nan if none)."""
    r = np.asarray(r, float).ravel()
    return float(np.sqrt(np.mean(r**2))) if r.size else float("nan")


# ------------------------------------------------------------------ the report
@dataclass(frozen=True, eq=False)
class Identification(JsonReport):
    """:func:`identify`'s result: reads as identification.json (``result["rank"]``); ``estimator`` is the fitted :class:`WireIdentifier`."""

    estimator: "WireIdentifier" = field(default=None, repr=False)


def identify(table, *, method: str = "lm", nominal: WireModel | None = None, seed: int | None = 0, heldout=None,
             pso: ParticleSwarm | None = None) -> "Identification":
    """Identify the wire model from a poses table: the content of ``identification.json``.

    Parameters
    ----------
    table : jawgauge.poses.PosesTable
        Rows with ``heldout`` set are not fitted; they (and ``heldout``, a
        second table, if given) test the predictions.
    method : "lm", "pso" or "both"
    nominal : WireModel, optional (default seed Table 5)
    seed : the swarm's seed

    Returns
    -------
    Identification
        Reads as format ``jawgauge-identification/1`` (docs/identification.md): ``parameters``,
        ``rank``, ``n_parameters``, ``identifiable_combinations``, ``fit``,
        ``methods``; and ``singular_values``, ``null_directions``, ``gauge``,
        ``noise_motor_deg``, ``heldout``, ``warnings``; ``.estimator`` the fitted model.
    """
    nominal = nominal or WireModel.nominal()
    fit_rows = table.subset(~table.heldout)
    if len(fit_rows) == 0:
        raise InputError(table.path, "every pose is marked heldout: nothing is left to fit", "mark the poses to fit with heldout = 0")
    est = WireIdentifier(method=method, nominal=nominal, pso=pso, random_state=seed).fit(
        fit_rows.joint_deg, fit_rows.motor_deg, joint_sigma_deg=fit_rows.sigma_deg)
    ident = est.identifiability_
    nom = nominal.vector
    q, m = fit_rows.joint_deg, fit_rows.motor_deg
    params = {
        n: {"nominal": float(nom[k]), "identified": float(est.params_[k]),
            "sigma": float(est.sigma_[k]) if ident.identifiable[k] and np.isfinite(est.sigma_[k]) else None,
            "identifiable": bool(ident.identifiable[k])}
        for k, n in enumerate(PARAMETER_NAMES)
    }
    methods = {}
    for name, res in est.methods_.items():
        res = dict(res)
        if "history" in res:
            res["history"] = [float(v) for v in res["history"]]
        methods[name] = res
    tests = [t for t in (table.subset(table.heldout) if table.heldout.any() else None, heldout) if t is not None and len(t)]
    held = None
    if tests:
        hq = np.vstack([t.joint_deg for t in tests])
        hm = np.vstack([t.motor_deg for t in tests])
        predicted = est.predict(hq)
        held = {"n_poses": int(len(hq)), "motor_rms_deg_nominal": rms(motor_angles_deg(hq, nom) - hm),
                "motor_rms_deg_identified": rms(predicted - hm),
                "per_motor_rms_deg_identified": [rms(predicted[:, j] - hm[:, j]) for j in range(N_JOINTS)]}
    return Identification({
        "format": FORMAT,
        "parameters": params,
        "rank": int(ident.rank),
        "n_parameters": _P,
        "identifiable_combinations": est.combinations(),
        "fit": {"motor_rms_deg_before": rms(motor_angles_deg(q, nom) - m), "motor_rms_deg_after": rms(est.predict(q) - m),
                "n_poses": int(len(q)), "method": method},
        "methods": methods,
        "singular_values": [float(v) for v in ident.singular_values],
        "null_directions": list(ident.null_directions),
        "gauge": list(ident.gauge),
        "noise_motor_deg": est.noise_deg_,
        "noise_scale": est.noise_scale_,
        "heldout": held,
        "warnings": list(ident.warnings),
    }, estimator=est)


def public(result) -> dict:
    """The JSON-ready part of :func:`identify`'s result (a plain dict's private ``_`` keys dropped)."""
    return {k: v for k, v in result.items() if not k.startswith("_")}


__all__ += ["public", "rms"]
