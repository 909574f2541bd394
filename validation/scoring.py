"""Scoring a method's angles against the truth of a sweep or the chessboard references.

A method's output is a :class:`MethodRun` (angles, its own 1-σ if it gives
one, ok flags, reasons, and the measured line's end points). Which of the
jaw's edges it is scored against (``target``):

* ``edge="lower"`` / ``"upper"``: the edge that is lower / upper on screen
  in the first frame; a tracking method keeps to that physical edge through
  a sweep past +-90 deg, and so does the score;
* ``edge="auto"``: the edge nearest to the method's first ok line.

Each ok frame's line is also assigned to the truth edge it lies on (its
midpoint within a quarter of the bar's width of that edge's line, its
orientation within 3 deg): ``wrong_edge_share`` is the share of ok frames
on the other edge or on neither (a distractor), which an RMSE alone would
mix up with accuracy.

Examples
--------
>>> from jawgauge.validation.polyrender import PolyScene, JawBar, truth_table
>>> scene = PolyScene(size_px=(320, 240), bar=JawBar(150, 36, 26, 24))
>>> truth = truth_table(scene, [0.0, 10.0, 20.0])
>>> run = MethodRun("exact", truth.lower_deg + 0.01, np.full(3, 0.01), np.ones(3, bool), ("", "", ""),
...                 truth.lower_px)
>>> s = score_run(run, truth, edge="lower", bound_deg=0.005)
>>> round(s.rmse_deg, 6), round(s.ratio, 3), round(s.rms_z, 3), s.wrong_edge_share
(0.01, 2.0, 1.0, 0.0)
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from .polyrender import TruthTable, wrap_line_deg

__all__ = ["MethodRun", "Score", "CaseScore", "target_edge", "line_edges", "score_run", "score_cases", "top_reasons"]


@dataclass(frozen=True)
class MethodRun:
    """One method's output over a sequence of frames (arrays of one entry per frame).

    ``angle_deg`` NaN where not ``ok``; ``sigma_deg`` NaN when the method
    gives no uncertainty; ``line_px`` ``(n, 2, 2)`` end points (NaN if none).
    """

    name: str
    angle_deg: np.ndarray
    sigma_deg: np.ndarray
    ok: np.ndarray
    reasons: tuple
    line_px: np.ndarray
    seconds: float = float("nan")

    def __post_init__(self):
        n = len(self.angle_deg)
        ang = np.asarray(self.angle_deg, float)
        ok = np.asarray(self.ok, bool) & np.isfinite(ang)
        line = np.asarray(self.line_px, float).reshape(n, 2, 2) if self.line_px is not None else np.full((n, 2, 2), np.nan)
        object.__setattr__(self, "angle_deg", ang)
        object.__setattr__(self, "sigma_deg", np.broadcast_to(np.asarray(self.sigma_deg, float), (n,)).copy())
        object.__setattr__(self, "ok", ok)
        object.__setattr__(self, "line_px", line)
        object.__setattr__(self, "reasons", tuple(self.reasons) if self.reasons is not None else ("",) * n)


@dataclass(frozen=True)
class Score:
    """How a method did on one condition (angles in degrees).

    ``ratio`` = ``rmse_deg / bound_deg``; ``rms_z`` = RMS(error / the method's
    own sigma) (NaN without sigmas); ``corr_angle`` the correlation of the
    error with the true jaw angle; ``rms_vs_reference_deg`` the RMS change
    from the same method on the lossless frames (encoded conditions), over
    the frames where both runs are ok and on the same edge.
    """

    method: str
    target: str
    n: int
    n_ok: int
    ok_share: float
    rmse_deg: float
    bias_deg: float
    max_abs_deg: float
    bound_deg: float
    ratio: float
    rms_z: float
    median_sigma_deg: float
    corr_angle: float
    wrong_edge_share: float
    top_reasons: tuple
    rms_vs_reference_deg: float = float("nan")
    n_vs_reference: int = 0


def _edge_lines(truth: TruthTable, i: int, axis: bool = False):
    lines = {"lower": truth.lower_px[i], "upper": truth.upper_px[i]}
    if axis:  # the bisector: both sides' lines run from the clevis to the tip
        lines["axis"] = 0.5 * (truth.lower_px[i] + truth.upper_px[i])
    return lines


def line_edges(run: MethodRun, truth: TruthTable, axis: bool = False) -> np.ndarray:
    """Per frame: ``"lower"``, ``"upper"`` (``"axis"`` too with ``axis``), ``"off"`` (on
    none of them) or ``""`` (not ok)."""
    out = np.full(len(run.ok), "", dtype=object)
    tol = 0.25 * (truth.bar_width_px if np.isfinite(truth.bar_width_px) else 40.0)
    for i in np.flatnonzero(run.ok):
        line = run.line_px[i]
        if not np.all(np.isfinite(line)):
            out[i] = "off"
            continue
        mid = line.mean(axis=0)
        best, best_d = "off", np.inf
        for name, seg in _edge_lines(truth, i, axis).items():
            u = (seg[1] - seg[0]) / np.linalg.norm(seg[1] - seg[0])
            r = mid - seg[0]
            dist = abs(r[0] * u[1] - r[1] * u[0])
            along = r @ u
            length = float(np.linalg.norm(seg[1] - seg[0]))
            turn = abs(float(wrap_line_deg(run.angle_deg[i] - truth.edge_deg(name)[i])))
            if dist < tol and -tol <= along <= length + tol and turn < 3.0 and dist < best_d:
                best, best_d = name, dist
        out[i] = best
    return out


def target_edge(run: MethodRun, truth: TruthTable, edge: str) -> str:
    """The jaw edge (``"lower"``/``"upper"``/``"axis"``) a method run with ``edge`` is meant to measure."""
    if edge == "axis":
        return "axis"
    if edge in ("lower", "upper"):
        first_lower = bool(truth.lower_on_screen[0])
        return ("lower" if first_lower else "upper") if edge == "lower" else ("upper" if first_lower else "lower")
    if edge != "auto":
        raise ValueError(f"edge must be 'auto', 'lower', 'upper' or 'axis', got {edge!r}")
    on = line_edges(run, truth)
    for e in on[run.ok]:
        if e in ("lower", "upper"):
            return e
    return "lower"


def top_reasons(reasons, ok, top: int = 2) -> tuple:
    """The ``top`` most common failure reasons as ``(reason, count)``, numbers in them blanked."""
    import re

    bad = [re.sub(r"[-+]?\d+(\.\d+)?", "#", r) or "(no reason)" for r, k in zip(reasons, ok) if not k]
    return tuple(Counter(bad).most_common(top))


def _rms(v) -> float:
    v = np.asarray(v, float)
    return float(np.sqrt(np.mean(v * v))) if v.size else float("nan")


def score_run(run: MethodRun, truth: TruthTable, *, edge: str = "lower", bound_deg: float = float("nan"), reference: MethodRun | None = None) -> Score:
    """Score one method's run against the truth (see :class:`Score`)."""
    if len(run.ok) != len(truth):
        raise ValueError(f"{run.name}: {len(run.ok)} frames against {len(truth)} truth rows")
    tgt = target_edge(run, truth, edge)
    ok = run.ok
    err = np.asarray(wrap_line_deg(run.angle_deg - truth.edge_deg(tgt)), float)[ok]
    sig = run.sigma_deg[ok]
    on = line_edges(run, truth, axis=tgt == "axis")[ok]
    n_ok = int(ok.sum())
    rmse = _rms(err)
    z = err / sig if np.all(np.isfinite(sig)) and n_ok else np.array([])
    corr = float("nan")
    if n_ok >= 3 and np.std(err) > 0 and np.std(truth.jaw_deg[ok]) > 0:
        corr = float(np.corrcoef(err, truth.jaw_deg[ok])[0, 1])
    vs, n_vs = float("nan"), 0
    if reference is not None:
        # the same physical edge in both runs (a method may pick the other edge on one of them)
        both = ok & reference.ok & (line_edges(run, truth, axis=tgt == "axis") == line_edges(reference, truth, axis=tgt == "axis"))
        n_vs = int(both.sum())
        vs = _rms(wrap_line_deg(run.angle_deg[both] - reference.angle_deg[both]))
    return Score(
        method=run.name, target=tgt, n=len(ok), n_ok=n_ok, ok_share=n_ok / len(ok) if len(ok) else float("nan"),
        rmse_deg=rmse, bias_deg=float(np.mean(err)) if n_ok else float("nan"),
        max_abs_deg=float(np.max(np.abs(err))) if n_ok else float("nan"),
        bound_deg=float(bound_deg), ratio=rmse / bound_deg if bound_deg > 0 else float("nan"),
        rms_z=_rms(z) if len(z) else float("nan"),
        median_sigma_deg=float(np.median(sig)) if n_ok and np.all(np.isfinite(sig)) else float("nan"),
        corr_angle=corr, wrong_edge_share=float(np.mean(on != tgt)) if n_ok else float("nan"),
        top_reasons=top_reasons(run.reasons, run.ok), rms_vs_reference_deg=vs, n_vs_reference=n_vs,
    )


@dataclass(frozen=True)
class CaseScore:
    """A method on the real chessboard edges.

    ``rmse_deg`` against the corner-line reference, with the reference's own
    RMS sigma beside it (``reference_sigma_deg``); ``rms_z_own`` =
    RMS(error / the method's sigma); ``rms_z_both`` = RMS(error / sqrt(sigma^2
    + reference sigma^2)).
    """

    method: str
    n: int
    n_ok: int
    ok_share: float
    rmse_deg: float
    bias_deg: float
    median_abs_deg: float
    reference_sigma_deg: float
    rms_z_own: float
    rms_z_both: float
    median_sigma_deg: float
    top_reasons: tuple


def score_cases(name: str, angle_deg, sigma_deg, ok, reasons, cases) -> CaseScore:
    """Score angles measured on :func:`jawgauge.validation.chessboard.edge_cases` against their references."""
    ang = np.asarray(angle_deg, float)
    sig = np.asarray(sigma_deg, float)
    ok = np.asarray(ok, bool) & np.isfinite(ang)
    ref = np.array([c.reference_deg for c in cases])
    rs = np.array([c.reference_sigma_deg for c in cases])
    err = np.asarray(wrap_line_deg(ang[ok] - ref[ok]), float)
    has_sig = bool(ok.any()) and np.all(np.isfinite(sig[ok]))
    return CaseScore(
        method=name, n=len(ok), n_ok=int(ok.sum()), ok_share=float(ok.mean()) if len(ok) else float("nan"),
        rmse_deg=_rms(err), bias_deg=float(np.mean(err)) if len(err) else float("nan"),
        median_abs_deg=float(np.median(np.abs(err))) if len(err) else float("nan"),
        reference_sigma_deg=_rms(rs[ok]) if ok.any() else _rms(rs),
        rms_z_own=_rms(err / sig[ok]) if has_sig else float("nan"),
        rms_z_both=_rms(err / np.hypot(sig[ok], rs[ok])) if has_sig else _rms(err / rs[ok]) if len(err) else float("nan"),
        median_sigma_deg=float(np.median(sig[ok])) if has_sig else float("nan"),
        top_reasons=top_reasons(reasons, ok),
    )

