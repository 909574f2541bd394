"""The teleop step: a master trajectory (recorded or simulated) → the master–slave loop → the slave's marker filmed and
tracked (seed 001 §3.3) → consistency figures, the slave trajectory, plots and a Rerun recording.

MASTER.csv (docs/teleop.md): ``t_s, x_m, y_m, z_m`` (the master's position in
its base frame, uniform at the loop's rate) and optionally ``clutch`` (1 held,
0 let go; default 1 throughout).

The measurement is the seed's: a square ArUco marker centred on the tool tip,
turning with the tip's frame, is rendered in camera frames
(:func:`jawgauge.validation.markers.render_marker`, blur and noise) along the
slave's true trajectory, the frames are written as an image folder, and the
folder is tracked by the ``track-markers`` step itself
(:func:`jawgauge.pipeline.track_markers.track_input`) in the frame of the
camera model's plane, which is the slave's base frame (``camera.json``'s
``plane``: the extrinsic a lab would calibrate). The tracked path is then
compared with the scaled master path (:func:`jawgauge.control.teleop.loop_figures`).

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> res = run_teleop_step(None, d / "out", TeleopConfig(zones=(), motion_scale=0.5), simulate_seed=0, camera_fps=10.0, duration_s=2.0, show_progress=False)
>>> sorted(p.name for p in (d / "out").iterdir() if p.suffix in (".csv", ".json"))
['camera.json', 'markers.csv', 'master.csv', 'slave.csv', 'teleop.json']
>>> res["format"], sorted(res["consistency"])
('jawgauge-teleop/1', ['tracked', 'tremor_free', 'true_slave'])
>>> bool(res["consistency"]["tremor_free"]["true_slave_rms_mm"] < 0.1)   # WFLC, 2 s: the hand's own motion followed
True
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from ..control.kinematics3d import end_pose, joint_frames, tip_position_mm
from ..control.safety import LinearZone, Operator, SphericalZone
from ..control.teleop import (TeleopConfig, TeleopRun, depth_limit_check, in_slave_frame, loop_figures, reach_and_grasp, run_teleop, simulate_operator,
                              task_static_depth_m, zone_depths)
from ..frames import write_image_folder
from ..io import InputError, atomic_directory, atomic_write_bytes, check_outside_input, read_csv_columns, read_json, write_csv, write_json
from ..report import JsonReport
from ..rerun_log import WORLD, open_run_log, spatial_blueprint, viewer_image
from ..validation.markers import MarkerScene, degrade, facing_rvec, render_marker
from ..vision.camera import CameraModel
from ..vision.markers import MarkerConfig
from .figures import png_bytes, pyplot
from .filter_tremor import check_uniform_rate
from .scene import log_moving_point, log_zone
from .track_markers import track_input

__all__ = ["MasterScene", "TeleopReport", "read_master_csv", "write_master_csv", "marker_poses", "run_teleop_step"]

FORMAT = "jawgauge-teleop/1"
ZONES_FORMAT = "jawgauge-zones/1"
#: a zones file's kinds; each zone's keys are its class's fields (those without a default required)
ZONE_KINDS = {"sphere": SphericalZone, "line": LinearZone}


@dataclass(frozen=True)
class MasterScene:
    """The camera that films the slave's marker: above the slave's home tip, looking down (−z of the base)."""

    image_size: tuple = (640, 480)
    focal_px: float = 800.0
    height_mm: float = 200.0
    marker_size_m: float = 0.012
    marker_id: int = 7
    tilt_deg: tuple = (18.0, 8.0, 15.0)  # the marker's tilt at home (x, y) and spin: away from the head-on flip
    blur_px: float = 0.8
    noise_dn: float = 2.0

    def camera(self, home_tip_mm) -> CameraModel:
        """The camera model, its plane = the slave's base frame (base → camera)."""
        R_cb = np.diag([1.0, -1.0, -1.0])  # camera x = base x, camera z = −base z (looking down)
        centre = np.asarray(home_tip_mm, float) * 1e-3 + np.array([0.0, 0.0, self.height_mm * 1e-3])
        t = -R_cb @ centre
        cam = CameraModel.ideal(tuple(self.image_size), self.focal_px)
        return cam.with_plane(cv2.Rodrigues(R_cb)[0].ravel(), t)


@dataclass(frozen=True, eq=False)
class TeleopReport(JsonReport):
    """teleop.json (docs/teleop.md) with the run and the tracked path beside it."""

    run: TeleopRun | None = None
    tracked_mm: np.ndarray | None = None
    frame_index: np.ndarray | None = None

    def summary(self) -> str:
        c = self.report["consistency"]
        z = self.report["zones"]
        zs = "; ".join(f"{q['name']} depth {q['slave_depth_mm']:.2f} mm ("
                       + (f"held to {q['depth_limit_mm']:.2f} in {q['held_samples']} samples, " if q.get("depth_limit_mm") is not None else "no limit, ")
                       + f"static {q['static_depth_mm']:.2f}, dynamic {q.get('dynamic_depth_mm', math.nan):.2f})" for q in z) or "no zones"
        return (f"{self.report['n_samples']} samples, {self.report['config']['tremor_filter']} filter, scale {self.report['config']['motion_scale']:g}: "
                f"tracked slave vs scaled master {c['tracked']['rms_mm']:.3f} mm RMS (max {c['tracked']['max_mm']:.3f}), "
                f"{100 * c['tracked']['tremor_power_removed']:.1f} % of 8-12 Hz power removed, delay {c['tracked']['delay_ms']:.1f} ms; {zs}")


def read_zones(path) -> tuple:
    """A zones file (``jawgauge-zones/1``, the slave's base frame, metres) → the zones; refused with the zone and the fix.

    ``{"format": "jawgauge-zones/1", "zones": [{"kind": "sphere", "centre_m": [x, y, z], "radius_m": r},
    {"kind": "line", "a_m": [...], "b_m": [...], "tolerance_m": t}]}``; each zone may state ``depth_limit_m``, the depth
    outside it the slave is never commanded beyond (docs/teleop.md).
    """
    path = Path(path)
    obj = read_json(path)
    if obj.get("format") != ZONES_FORMAT:
        raise InputError(path, f"format is {obj.get('format')!r}, not {ZONES_FORMAT!r}", f'write "format": "{ZONES_FORMAT}" (docs/teleop.md)')
    items = obj.get("zones")
    if not isinstance(items, list):
        raise InputError(path, '"zones" is missing or not a list', 'write "zones": [{"kind": "sphere", "centre_m": [x, y, z], "radius_m": r}, ...]')
    zones = []
    for k, item in enumerate(items):
        where = f"zone {k}"
        kind = item.get("kind") if isinstance(item, dict) else None
        if kind not in ZONE_KINDS:
            raise InputError(path, f"{where}: kind is {kind!r}", 'give "kind": "sphere" or "line"')
        fields = dataclasses.fields(ZONE_KINDS[kind])
        required = {f.name for f in fields if f.default is dataclasses.MISSING}
        optional = {f.name for f in fields} - required
        missing, unknown = required - set(item), set(item) - required - optional - {"kind"}
        if missing or unknown:
            raise InputError(path, f"{where} ({kind}): " + ("missing " + ", ".join(sorted(missing)) if missing else "unknown " + ", ".join(sorted(unknown))),
                             f"a {kind} has {', '.join(sorted(required))} and optionally {', '.join(sorted(optional))} (metres, the slave's base frame)")
        try:
            zones.append(ZONE_KINDS[kind](**{key: value for key, value in item.items() if key != "kind"}))
        except (TypeError, ValueError) as exc:
            raise InputError(path, f"{where} ({kind}): {exc}", "give 3-D points as [x, y, z] and lengths as numbers, in metres") from None
    return tuple(zones)


def read_master_csv(path, rate_hz: float):
    """``t_s, x_m, y_m, z_m[, clutch]`` → t (N,), master (N, 3) m, clutch (N,) bool; refused with the file, line and fix."""
    path = Path(path)
    cols = read_csv_columns(path, ["t_s", "x_m", "y_m", "z_m"], optional=["clutch"], integer=["clutch"], increasing="t_s")
    t = cols["t_s"]
    check_uniform_rate(path, t, rate_hz)
    clutch = cols.get("clutch")
    if clutch is None:
        clutch = np.ones(len(t), int)
    bad = np.flatnonzero((clutch != 0) & (clutch != 1))
    if len(bad):
        raise InputError(path, f"clutch is {int(clutch[bad[0]])}, not 0 or 1", "write 1 where the operator holds the clutch, 0 where they let go",
                         line=int(bad[0]) + 2)
    return t, np.column_stack([cols["x_m"], cols["y_m"], cols["z_m"]]), clutch.astype(bool)


def write_master_csv(path, t_s, master_m, clutch) -> Path:
    """MASTER.csv whole or not at all."""
    m = np.asarray(master_m, float)
    return write_csv(path, {"t_s": np.asarray(t_s, float), "x_m": m[:, 0], "y_m": m[:, 1], "z_m": m[:, 2], "clutch": np.asarray(clutch).astype(np.int64)},
                     {"t_s": "%.6f", "x_m": "%.9g", "y_m": "%.9g", "z_m": "%.9g"})


def marker_poses(joint_deg, config: TeleopConfig, scene: MasterScene, camera: CameraModel):
    """The marker's poses in the camera frame (rvec, tvec m) for joints (N, 6): centred on the tip, turning with the tip's frame."""
    R_cb = camera.plane_rotation
    t_cb = np.asarray(camera.plane_tvec, float)
    home = end_pose(np.asarray(config.home_deg, float), config.arm)
    R_face = cv2.Rodrigues(np.asarray(facing_rvec(*scene.tilt_deg), float).reshape(3, 1))[0]
    R_tip_marker = home[:3, :3].T @ R_cb.T @ R_face
    rv, tv = [], []
    for q in np.asarray(joint_deg, float):
        T = joint_frames(q, config.arm)[-1]
        rv.append(cv2.Rodrigues(R_cb @ T[:3, :3] @ R_tip_marker)[0].ravel())
        tv.append(R_cb @ (T[:3, 3] * 1e-3) + t_cb)
    return np.array(rv), np.array(tv)


def _frames(rv, tv, scene: MasterScene, camera: CameraModel, rng):
    ms = MarkerScene(size_m=scene.marker_size_m, marker_id=scene.marker_id)
    for r, t in zip(rv, tv):
        img = render_marker(ms, camera.K, None, r, t, camera.image_size, supersample=3)
        yield degrade(img, blur_px=scene.blur_px, noise_dn=scene.noise_dn, rng=rng)


def run_teleop_step(master_csv, out_dir, config: TeleopConfig = TeleopConfig(), *, simulate_seed: int | None = None, duration_s: float | None = None,
                    scene: MasterScene = MasterScene(), camera_fps: float = 50.0, operator: Operator = Operator(), rrd: bool = True,
                    overwrite: bool = False, show_progress: bool | None = None, hold_at_static_depth: bool = False) -> TeleopReport:
    """Run the loop on ``master_csv`` (or, with ``simulate_seed``, on a simulated reach-and-grasp, written as master.csv),
    film and track the slave's marker, and write ``out_dir`` whole or not at all.

    ``hold_at_static_depth`` (simulated operator only): a zone without a depth limit of its own gets the static depth
    of the task's push into it (:func:`jawgauge.control.teleop.task_static_depth_m`), stated before the run."""
    if (master_csv is None) == (simulate_seed is None):
        raise InputError(None, "give a master trajectory or ask for a simulated one, not both or neither", "pass MASTER.csv, or --simulate SEED")
    if hold_at_static_depth and master_csv is not None:
        raise InputError(master_csv, "a recorded master has no intent, so the static depth of its push is unknown",
                         "give the zones' depth limit in mm (--zone-depth-mm D), or --zone-depth-mm none (the force alone)")
    rate = config.rate_hz
    step = int(round(rate / camera_fps))
    if step < 1 or abs(rate / step - camera_fps) > 1e-6 * camera_fps:
        raise InputError(None, f"the camera's {camera_fps:g} fps does not divide the loop's {rate:g} Hz", f"give --camera-fps {rate:g}/n, e.g. {rate / 2:g}")
    session = None
    if master_csv is not None:
        check_outside_input(master_csv, out_dir)
        t, master, clutch = read_master_csv(master_csv, rate)
        run = run_teleop(t, master, clutch, config)
    else:
        plan = reach_and_grasp(config)
        if duration_s is not None:
            n = max(2, int(round(duration_s * rate)))
            plan = replace(plan, t_s=plan.t_s[:n], intent_m=plan.intent_m[:n], clutch=plan.clutch[:n])
        if hold_at_static_depth:
            config = replace(config, zones=tuple(z if z.depth_limit_m is not None else replace(z, depth_limit_m=task_static_depth_m(plan, config, z, operator=operator))
                                                 for z in config.zones))
        session = simulate_operator(plan, config, np.random.default_rng(simulate_seed), operator=operator)
        run = session.run
    home_tip = tip_position_mm(np.asarray(config.home_deg, float), config.arm)
    camera = scene.camera(home_tip)
    idx = np.arange(0, run.n, step)
    rv, tv = marker_poses(run.joint_deg[idx], config, scene, camera)
    rng = np.random.default_rng(0 if simulate_seed is None else simulate_seed + 1)
    with atomic_directory(out_dir, overwrite=overwrite) as tmp:
        if session is not None:
            write_master_csv(tmp / "master.csv", run.t_s, run.master_m, run.clutch)
        camera.to_json(tmp / "camera.json")
        # camera frames numbered 0, 1, 2 … so that the folder's times (number / fps) are the loop's times
        write_image_folder(tmp / "frames", _frames(rv, tv, scene, camera, rng), list(range(len(idx))), show_progress=False)
        track = track_input(tmp / "frames", camera, MarkerConfig(size_m=scene.marker_size_m, ids=(scene.marker_id,)), fps=camera_fps,
                            frame_ref="plane", out=tmp / "markers.csv", show_progress=show_progress)
        tracked = np.full((len(idx), 3), np.nan)
        ok = track.ok.astype(bool)
        pos = {int(f): p for f, p, g in zip(track.frame, track.position_m, ok) if g}
        for k in range(len(idx)):
            if k in pos:
                tracked[k] = pos[k] * 1e3
        report = _make_report(run, config, scene, camera_fps, idx, tracked, session, master_csv)
        _write_slave_csv(tmp / "slave.csv", run, idx, tracked)
        write_json(tmp / "teleop.json", report.to_json())
        _plot(tmp / "teleop.png", run, idx, tracked, config)
        if rrd:
            _log_rrd(tmp / "teleop.rrd", run, idx, tracked, config, camera, tmp / "frames", session)
    return replace(report, run=run, tracked_mm=tracked, frame_index=idx)


def _make_report(run: TeleopRun, config: TeleopConfig, scene: MasterScene, camera_fps, idx, tracked, session, master_csv) -> TeleopReport:
    good = np.all(np.isfinite(tracked), axis=1)
    t_cam = run.t_s[idx]
    consistency = {}
    if good.all() and len(idx) > 30:
        consistency["tracked"] = loop_figures(t_cam, run.reference_mm[idx], tracked, rate_hz=camera_fps, zones=config.zones).to_dict()
    else:  # a frame without a trusted pose: figures on the frames that have one would mix rates; say so
        consistency["tracked"] = {"rms_mm": math.nan, "max_mm": math.nan, "tremor_power_removed": math.nan, "delay_ms": math.nan,
                                  "n_samples": int(good.sum()), "zone_depth_mm": []}
    consistency["true_slave"] = loop_figures(run.t_s, run.reference_mm, run.slave_mm, rate_hz=config.rate_hz, zones=config.zones).to_dict()
    if session is not None:  # against the scaled master without its tremor (the hand's own motion): what the filter should leave
        voluntary = in_slave_frame(run, session.hand_m, config)
        d_tr = np.linalg.norm(tracked[good] - voluntary[idx][good], axis=1)
        d_sl = np.linalg.norm(run.slave_mm - voluntary, axis=1)
        consistency["tremor_free"] = {"tracked_rms_mm": float(np.sqrt(np.mean(d_tr ** 2))) if len(d_tr) else math.nan,
                                      "tracked_max_mm": float(d_tr.max()) if len(d_tr) else math.nan,
                                      "true_slave_rms_mm": float(np.sqrt(np.mean(d_sl ** 2))), "true_slave_max_mm": float(d_sl.max())}
    track_err = np.linalg.norm(tracked[good] - run.slave_mm[idx][good], axis=1)
    zones = []
    depths = zone_depths(session, config) if session is not None else None
    for k, zone in enumerate(config.zones):
        entry = {"name": f"zone{k}", "kind": "sphere" if hasattr(zone, "radius_m") else "line",
                 "reference_depth_mm": float(np.max(np.linalg.norm(zone.penetration(run.reference_mm * 1e-3), axis=1)) * 1e3),
                 "slave_depth_mm": consistency["true_slave"]["zone_depth_mm"][k],
                 "tracked_depth_mm": (consistency["tracked"]["zone_depth_mm"] or [math.nan] * len(config.zones))[k]}
        if depths is not None:
            entry.update(depths[k])  # intent, hand, static and dynamic depths, the depth limit (control.teleop.zone_depths)
            entry["tracked_within_static_depth"] = bool(entry["tracked_depth_mm"] <= entry["static_depth_mm"] + 1e-9)
        else:
            entry["static_depth_mm"] = math.nan  # a recording has no intent: the depth a steady push would reach is unknown
            entry.update(depth_limit_check(zone, entry["slave_depth_mm"]))
        entry["held_samples"] = int(run.held.sum())
        zones.append(entry)
    # the contract's keys (../shared/DESIGN.md, teleop): the slave as the seed measures it, by its tracked marker
    measured = consistency["tracked"] if math.isfinite(consistency["tracked"]["rms_mm"]) else consistency["true_slave"]
    report = {
        "format": FORMAT,
        "scale": config.motion_scale,
        "filter": config.tremor_filter,
        "consistency_mm": {"rms": measured["rms_mm"], "max": measured["max_mm"]},
        "tremor_removed": measured["tremor_power_removed"],
        "delay_ms": measured["delay_ms"],
        "zone_penetration_mm": {z["name"]: z["tracked_depth_mm"] if measured is consistency["tracked"] else z["slave_depth_mm"] for z in zones} or None,
        "measured_by": "tracked marker" if measured is consistency["tracked"] else "true slave (a frame without a trusted marker pose)",
        "master": str(master_csv) if master_csv is not None else "simulated reach-and-grasp",
        "n_samples": run.n,
        "rate_hz": config.rate_hz,
        "config": {"motion_scale": config.motion_scale, "rotation": [list(r) for r in config.rotation], "tremor_filter": config.tremor_filter,
                   "filter_order": config.filter_order, "filter_band_hz": list(config.filter_band_hz),
                   "zone_stiffness_n_per_m": config.zone_stiffness_n_per_m, "zone_damping_n_s_per_m": config.zone_damping_n_s_per_m,
                   "home_deg": list(config.home_deg)},
        "camera": {"fps": camera_fps, "frames": int(len(idx)), "tracked_ok": int(good.sum()), "marker_size_m": scene.marker_size_m,
                   "height_mm": scene.height_mm, "focal_px": scene.focal_px},
        "consistency": consistency,
        "tracking_error_mm": {"rms": float(np.sqrt(np.mean(track_err ** 2))) if len(track_err) else math.nan,
                              "max": float(track_err.max()) if len(track_err) else math.nan},
        "ik": {"unreached_samples": int((~run.reached).sum()), "singular_samples": int(run.singular.sum())},
        "max_force_n": float(np.max(np.linalg.norm(run.force_n, axis=1))),
        "zones": zones,
    }
    if session is not None:
        report["events"] = [{"name": n, "t_s": t} for n, t in session.plan.events]
    return TeleopReport(report)


def _write_slave_csv(path, run: TeleopRun, idx, tracked) -> None:
    tr = np.full((run.n, 3), np.nan)
    tr[idx] = tracked
    start = run.slave_mm[0]
    cols = {"t_s": run.t_s, "x_m": (run.slave_mm[:, 0] - start[0]) * 1e-3, "y_m": (run.slave_mm[:, 1] - start[1]) * 1e-3,
            "z_m": (run.slave_mm[:, 2] - start[2]) * 1e-3, "clutch": run.clutch.astype(np.int64)}
    for name, arr in (("ref", run.reference_mm), ("cmd", run.command_mm), ("slave", run.slave_mm), ("tracked", tr)):
        for a, axis in enumerate("xyz"):
            cols[f"{name}_{axis}_mm"] = arr[:, a]
    for j in range(6):
        cols[f"joint{j + 1}_deg"] = run.joint_deg[:, j]
    for j in range(6):
        cols[f"motor{j + 1}_deg"] = run.motor_deg[:, j]
    for a, axis in enumerate("xyz"):
        cols[f"force_{axis}_n"] = run.force_n[:, a]
    cols["reached"] = run.reached.astype(np.int64)
    cols["singular"] = run.singular.astype(np.int64)
    cols["held"] = run.held.astype(np.int64)
    write_csv(path, cols, {c: "%.9g" for c in cols if c not in ("clutch", "reached", "singular", "held")} | {"t_s": "%.6f"})


def _plot(path, run: TeleopRun, idx, tracked, config: TeleopConfig) -> None:
    fig, axes = pyplot().subplots(4, 1, figsize=(9, 10), sharex=True)
    for a, axis in enumerate("xyz"):
        ax = axes[a]
        ax.plot(run.t_s, run.reference_mm[:, a], lw=0.8, label="scaled master (reference)")
        ax.plot(run.t_s, run.slave_mm[:, a], lw=0.8, label="slave (true)")
        ax.plot(run.t_s[idx], tracked[:, a], ".", ms=2, label="slave (tracked marker)")
        ax.set_ylabel(f"{axis} (mm)")
    axes[0].legend(fontsize=8, loc="best")
    err = np.linalg.norm(tracked - run.reference_mm[idx], axis=1)
    axes[3].plot(run.t_s[idx], err, lw=0.8, label="|tracked − reference|")
    axes[3].plot(run.t_s, np.linalg.norm(run.slave_mm - run.reference_mm, axis=1), lw=0.8, label="|true slave − reference|")
    axes[3].set_ylabel("mm")
    axes[3].set_xlabel("t (s)")
    axes[3].legend(fontsize=8)
    fig.suptitle(f"teleop: scale {config.motion_scale:g}, {config.tremor_filter} filter")
    atomic_write_bytes(path, png_bytes(fig, dpi=90))


def _log_rrd(path, run: TeleopRun, idx, tracked, config: TeleopConfig, camera: CameraModel, frames_dir, session) -> None:
    """The master and slave paths (slave base frame, m), the zones, the marker view."""
    import rerun as rr

    from ..frames import open_source

    with open_run_log(path, recording_name="teleop", blueprint=spatial_blueprint()) as log:
        log.log_static(WORLD, rr.ViewCoordinates.RFU)
        log_moving_point(log, "reference", run.t_s, run.reference_mm * 1e-3)
        log_moving_point(log, "slave", run.t_s, run.slave_mm * 1e-3)
        good = np.all(np.isfinite(tracked), axis=1)
        if good.any():
            log_moving_point(log, "tracked", run.t_s[idx][good], tracked[good] * 1e-3)
        for k, zone in enumerate(config.zones):
            log_zone(log, f"zone{k}", zone)
        for k, (_, _, img) in enumerate(open_source(frames_dir, fps=config.rate_hz)):
            log.log_frame(k, float(run.t_s[idx[k]]), viewer_image(img))
        log.log_text("teleop: master and slave paths in the slave's base frame; the marker's camera view")
