"""The repeatability step: a trajectory CSV → stops → targets → ISO 9283 RP (and AP) → table, plot, JSON.

Writes into ``out_dir`` (created if needed), each file whole:
``repeatability.json`` (``jawgauge-repeatability/1``), ``repeatability.csv``
(one row per target), ``dwells.csv`` (one row per stop), ``repeatability.png``,
and with ``rrd`` a Rerun recording of the path, the attained positions and the
targets with a sphere of radius RP.

Examples
--------
>>> import tempfile, pathlib
>>> from jawgauge.io import write_csv
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> t = np.arange(0, 8, 0.02)
>>> x = 0.05 * (np.floor(t) % 2) + 1e-4 * np.random.default_rng(0).standard_normal(t.size)
>>> n = t.size
>>> cols = {"frame": np.arange(n), "time_s": t, "marker_id": np.zeros(n, int), "x_m": x, "y_m": 0 * x, "z_m": 0.5 + 0 * x,
...         "rx_rad": 0 * x, "ry_rad": 0 * x, "rz_rad": 0 * x, "reproj_px": 0 * x, "ok": np.ones(n, int)}
>>> _ = write_csv(d / "traj.csv", cols)
>>> res = run_repeatability(d / "traj.csv", d / "rep")
>>> [(tg.id, tg.stats.n) for tg in res.targets], sorted(p.name for p in (d / "rep").iterdir())
([('T1', 4), ('T2', 4)], ['dwells.csv', 'repeatability.csv', 'repeatability.json', 'repeatability.png'])
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from ..calibration.repeatability import RepeatabilityResult, read_targets, read_trajectory, trajectory_repeatability
from ..io import atomic_write_bytes, write_csv, write_json
from ..rerun_log import WORLD_TARGETS, FrameClock, as_points_m, open_run_log, run_logger, spatial_blueprint
from .figures import png_bytes, pyplot
from .scene import log_moving_point, log_world

__all__ = ["run_repeatability", "repeatability_figure", "log_targets"]


def run_repeatability(traj_path, out_dir, *, marker_id: int | None = None, targets_path=None, min_dwell_s: float = 0.5,
                      speed_m_per_s: float | None = None, group_radius_m: float | None = None, rrd=None) -> RepeatabilityResult:
    """Read the trajectory (and the commanded targets), find the stops and their targets, write the outputs."""
    traj = read_trajectory(traj_path, marker_id)
    targets = read_targets(targets_path) if targets_path is not None else None
    result = trajectory_repeatability(traj.t_s, traj.position_m, targets=targets, min_dwell_s=min_dwell_s, speed_m_per_s=speed_m_per_s,
                           group_radius_m=group_radius_m, marker_id=traj.marker_id, path=traj.path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = result.to_json()
    doc["input"] = str(traj_path)
    write_json(out / "repeatability.json", doc)
    write_csv(out / "repeatability.csv", _target_table(result), {c: "%.6g" for c in ("x_m", "y_m", "z_m", "l_mean_m", "s_l_m", "rp_m", "ap_m")})
    write_csv(out / "dwells.csv", _dwell_table(result), {c: "%.9g" for c in ("t_start_s", "t_end_s", "x_m", "y_m", "z_m", "spread_m")})
    atomic_write_bytes(out / "repeatability.png", png_bytes(repeatability_figure(traj, result)))
    if rrd is not None:
        _log_rrd(rrd, traj, result)
    return result


def _target_table(result: RepeatabilityResult) -> dict:
    ts = result.targets
    nan = float("nan")
    return {
        "target": [t.id for t in ts], "n": np.array([t.stats.n for t in ts]),
        "x_m": np.array([t.stats.barycentre_m[0] for t in ts]), "y_m": np.array([t.stats.barycentre_m[1] for t in ts]),
        "z_m": np.array([t.stats.barycentre_m[2] for t in ts]),
        "l_mean_m": np.array([t.stats.l_mean_m for t in ts]), "s_l_m": np.array([t.stats.s_l_m for t in ts]),
        "rp_m": np.array([t.stats.rp_m for t in ts]), "ap_m": np.array([nan if t.stats.ap_m is None else t.stats.ap_m for t in ts]),
    }


def _dwell_table(result: RepeatabilityResult) -> dict:
    ds = result.dwells
    names = [result.targets[[i for i, t in enumerate(result.targets) if k in t.dwells][0]].id for k in range(len(ds))]
    return {
        "dwell": np.arange(len(ds)), "target": names,
        "t_start_s": np.array([d.t_start_s for d in ds]), "t_end_s": np.array([d.t_end_s for d in ds]),
        "n_samples": np.array([d.n_samples for d in ds]),
        "x_m": np.array([d.position_m[0] for d in ds]), "y_m": np.array([d.position_m[1] for d in ds]), "z_m": np.array([d.position_m[2] for d in ds]),
        "spread_m": np.array([d.spread_m for d in ds]),
    }


def repeatability_figure(traj, result: RepeatabilityResult):
    """Left: the path and the attained positions on the two axes that spread most, per target; right: RP (and AP) per target, mm."""
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.5), gridspec_kw={"width_ratios": [3, 2]})
    pos = traj.position_m * 1e3
    a, b = np.argsort(np.ptp(pos, axis=0))[::-1][:2]
    names = "xyz"
    ax.plot(pos[:, a], pos[:, b], color="0.75", lw=0.8, label="path")
    for k, tg in enumerate(result.targets):
        P = np.array([result.dwells[i].position_m for i in tg.dwells]) * 1e3
        ax.scatter(P[:, a], P[:, b], s=18, color=f"C{k % 10}", label=tg.id, zorder=3)
        ax.annotate(tg.id, (tg.stats.barycentre_m[a] * 1e3, tg.stats.barycentre_m[b] * 1e3), xytext=(6, 6), textcoords="offset points")
    ax.set_xlabel(f"{names[a]} [mm]")
    ax.set_ylabel(f"{names[b]} [mm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"stops of marker {result.marker_id} ({len(result.dwells)})")
    ax.legend(fontsize=8, loc="best")
    x = np.arange(len(result.targets))
    rp = [t.stats.rp_m * 1e3 if t.stats.n > 1 else 0.0 for t in result.targets]
    bx.bar(x - 0.2, rp, width=0.4, label="RP = l + 3 S_l")
    if any(t.stats.ap_m is not None for t in result.targets):
        bx.bar(x + 0.2, [0.0 if t.stats.ap_m is None else t.stats.ap_m * 1e3 for t in result.targets], width=0.4, label="AP")
    bx.set_xticks(x, [f"{t.id}\nn={t.stats.n}" for t in result.targets])
    bx.set_ylabel("mm")
    bx.set_title("ISO 9283 per target")
    bx.legend(fontsize=8)
    return fig


def _log_rrd(rrd, traj, result: RepeatabilityResult) -> None:
    """The path on ``camera_time`` and ``frame``: a trajectory CSV's ``time_s`` is the camera clock (no drive clock is known)."""
    fc = FrameClock()
    with open_run_log(rrd, recording_name=f"repeatability marker {result.marker_id}", blueprint=spatial_blueprint(timeline=fc.panel_timeline)) as log:
        log_world(log, "camera")
        log_moving_point(log, f"marker_{traj.marker_id}", traj.t_s, traj.position_m, frame=traj.frame, timeline=fc.timeline)
        fc.log_note(log, traj.t_s, traj.frame, "the tracked positions")
        ts = result.targets
        log_targets(log, [t.id for t in ts], [t.stats.barycentre_m for t in ts], [t.stats.rp_m if t.stats.n > 1 else np.nan for t in ts],
                    [d.position_m for d in result.dwells], [f"stop {i}" for i in range(len(result.dwells))])
        log.log_text(f"repeatability: {result.summary()}", t_s=float(traj.t_s[-1]), frame=int(traj.frame[-1]), timeline=fc.timeline)


@run_logger
def log_targets(log, names, barycentres_m, rp_m, attained_m=(), labels=()) -> None:
    """Repeatability targets: barycentres labelled by name, a sphere of radius RP about each
    (where known), and the attained positions (static, ``world/targets``)."""
    bary = as_points_m(barycentres_m, "barycentres_m")
    log.log_static(WORLD_TARGETS, rr.Points3D(bary, labels=[str(n) for n in names], radii=rr.components.Radius.ui_points(5.0),
                                              colors=[(49, 130, 189)]))
    rp = np.asarray(rp_m, float).ravel()
    known = np.isfinite(rp) & (rp > 0)
    if np.any(known):
        log.log_static(WORLD_TARGETS + "/rp", rr.Ellipsoids3D(centers=bary[known], radii=rp[known], colors=[(49, 130, 189, 90)],
                                                             fill_mode="MajorWireframe"))
    att = as_points_m(attained_m, "attained_m")
    if len(att):
        log.log_static(WORLD_TARGETS + "/attained", rr.Points3D(att, labels=[str(x) for x in labels] or None,
                                                               radii=rr.components.Radius.ui_points(3.0), colors=[(230, 85, 13)]))
