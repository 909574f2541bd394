"""The measure step: frames → vision's jaw angle per frame → ``angles.csv`` (and a Rerun recording).

Examples
--------
>>> import tempfile, pathlib, cv2, numpy as np
>>> from scipy.special import erf
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> y, x = np.mgrid[0:120, 0:160]
>>> for n, a in enumerate((5.0, 6.0, 7.0)):
...     r = np.radians(a); dd = (x - 80) * np.sin(r) + (y - 60) * np.cos(r)
...     _ = cv2.imwrite(str(d / f"{n:06d}.png"), (60 + 120 * 0.5 * (1 + erf(dd / 1.5))).astype(np.uint8))
>>> res = measure_input(d, fps=10.0, out=d.parent / (d.name + "_angles.csv"))
>>> np.round(res.theta_deg, 2).tolist()
[0.0, 1.0, 2.0]
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr

from ..frames import UNREADABLE, open_source
from ..io import InputError
from ..rerun_log import (ARM_LINKS, PALETTE, TIME, FrameClock, as_points_px, check_name, default_blueprint, log_jaw_angle, open_run_log, run_logger,
                         viewer_image)
from ..vision.measure import MeasureConfig, MeasureResult, measure_frames

__all__ = ["measure_input", "measure_joints", "JointsRun", "log_arm_frame"]


def measure_input(path, config: MeasureConfig = MeasureConfig(), *, fps: float | None = None, order: str = "natural",
                  out=None, rrd=None, show_progress: bool | None = None, strict: bool = False) -> MeasureResult:
    """Measure a recording folder, video or image folder; write ``out`` (the angles CSV) and,
    with ``rrd``, a Rerun recording of every frame with its edge points, line and angle.

    An image folder is read in ``order`` (:func:`jawgauge.frames.open_source`) and its
    result carries each frame's file name (``source``, a CSV column).

    An image file that cannot be decoded is a frame without a trustworthy edge:
    its row has ``ok = 0`` and the reason, and the summary counts it. Only when
    no frame can be read does it stop (an :class:`InputError`); ``strict``
    stops at the first unreadable image instead.
    """
    source = open_source(Path(path), fps=fps, order=order, unreadable="raise" if strict else "mark")
    if rrd is None:
        result = measure_frames(source, config, total=source.n_frames, show_progress=show_progress)
    else:
        result = _measure_with_rerun(source, config, Path(rrd), show_progress)
    if len(result) and all(r.startswith(UNREADABLE) for r in result.reasons):
        raise InputError(path, f"no frame can be read (frame {int(result.frame[0])}: {result.reasons[0]})",
                         "re-export the images as PNG or TIFF (corrupt or truncated files)")
    if source.file_names is not None:
        result = dataclasses.replace(result, source=source.file_names)
    if out is not None:
        result.to_csv(out)
    return result


def _measure_with_rerun(source, config: MeasureConfig, rrd: Path, show_progress) -> MeasureResult:
    """Measure, logging each frame with its overlays into one Rerun recording.

    A recording folder synced by ``jawgauge sync`` (its ``sync.json``) has its
    frames and angles on the drive clock (``time``). Otherwise no drive clock is
    known: they go on ``camera_time`` (the source's seconds, camera clock) and
    ``frame`` (frame alone where the source has no times: an image folder
    without ``--fps``), never on ``time``; the layout's time panel then starts on ``frame``.
    """
    fc = FrameClock.of(source.path)
    with open_run_log(rrd, blueprint=default_blueprint(timeline=fc.panel_timeline)) as log:

        def log_one(image, m):
            t = fc.seconds(m.time_s)
            log.log_frame(m.frame, None if t is None else float(t), viewer_image(image), edge_points_px=m.edge_points_px,
                          edge_line_px=m.line_px if m.ok else None, timeline=fc.timeline)

        result = measure_frames(source, config, total=source.n_frames, on_frame=log_one, show_progress=show_progress)
        t = fc.seconds(result.time_s)
        log_jaw_angle(log, t, result.angle_deg, sigma_deg=result.sigma_deg, frame=result.frame, timeline=fc.timeline)
        fc.log_note(log, t, result.frame, "frames and angles")  # at the first frame, on the timelines the frames are on
    return result


# ----------------------------------------------------------------- every joint of an arm (seed 001)
@dataclass(frozen=True)
class JointsRun:
    """What :func:`measure_joints` did: the per-frame result, the poses table (or None) and the files written."""

    result: object
    poses: object
    out: Path
    poses_path: Path | None


def measure_joints(path, joints, out, *, poses=None, rrd=None, method: str = "ours", show_progress=None) -> JointsRun:
    """Every joint angle of every frame of ``path`` (:mod:`jawgauge.vision.joints`) → the joints CSV ``out``.

    ``joints`` is a ``joints.json`` path (or a :class:`~jawgauge.vision.joints.JointsConfig`).
    With ``poses`` a poses table is assembled from the measured joint angles and
    the input's ``motors.csv`` (an arm recording: the motor angles at rest),
    frames matched by number, only frames whose joints are all ok; its
    ``heldout`` column comes from ``motors.csv``. ``rrd`` logs every frame with
    each link's fitted line, the joint and motor angles (and the truth of a
    simulated rig).
    """
    from ..poses import PosesTable, write_poses_csv
    from ..vision.joints import JointsConfig, measure_joint_frames, read_joints_config
    from .arm import is_arm_rig, load_arm_rig

    config = joints if isinstance(joints, JointsConfig) else read_joints_config(joints)
    source = open_source(Path(path))
    rig = load_arm_rig(path) if Path(path).is_dir() and is_arm_rig(path) else None
    if poses is not None and rig is None:
        raise InputError(Path(path) / "motors.csv", "--poses needs the motor angles at rest, and the input has no motors.csv",
                         "point to an arm recording (jawgauge simulate --instrument arm6, or a rig's export with motors.csv)")
    if rrd is None:
        result = measure_joint_frames(source, config, method=method, total=source.n_frames, show_progress=show_progress)
    else:
        result = _joints_with_rerun(source, config, method, Path(rrd), rig, show_progress)
    result.to_csv(out)
    table, poses_path = None, None
    if poses is not None:
        index = {int(f): i for i, f in enumerate(rig.frame)}
        keep = [k for k, f in enumerate(result.frame) if int(f) in index and result.ok[k].all()]
        if not keep:
            raise InputError(Path(path), "no frame has every joint measured", "check joints.json against the first frame")
        rows = [index[int(result.frame[k])] for k in keep]
        table = PosesTable(result.joint_deg[keep], rig.motors[rows], result.joint_sigma_deg[keep] if method == "ours" else None, rig.heldout[rows])
        poses_path = write_poses_csv(poses, table)
    return JointsRun(result, table, Path(out), poses_path)


def _joints_with_rerun(source, config, method, rrd: Path, rig, show_progress):
    from ..rerun_log import RunLog, arm_blueprint, arm_path
    from ..vision.joints import measure_joint_frames

    names = ["base"] + [f"link{k + 1}" for k in range(len(config.links))]
    fc = FrameClock.of(source.path)  # the frames' seconds: the drive clock with a sync.json, else camera_time (or frame alone)
    with RunLog(rrd, recording_name=f"measure --joints {Path(source.path).name}", blueprint=arm_blueprint()) as log:
        def log_one(image, n, t, m):
            t = fc.seconds(t)
            log_arm_frame(log, n, None if t is None else float(t), viewer_image(image),
                          {nm: m.lines_px[k] if m.link_ok[k] else None for k, nm in enumerate(names)}, timeline=fc.timeline)

        result = measure_joint_frames(source, config, method=method, on_frame=log_one, total=source.n_frames, show_progress=show_progress)
        t = fc.seconds(result.time_s)
        for j, name in enumerate(config.joints):
            log.log_series(arm_path("joint", j + 1), t, result.joint_deg[:, j], frame=result.frame, timeline=fc.timeline, name=f"{name} measured")
        if rig is not None:
            index = {int(f): i for i, f in enumerate(rig.frame)}
            rows = [index.get(int(f)) for f in result.frame]
            have = np.array([r is not None for r in rows], dtype=bool)
            idx = [r for r in rows if r is not None]
            t_have = None if t is None else t[have]
            for j in range(6):
                log.log_series(arm_path("motor", j + 1), t_have, rig.motors[idx, j], frame=result.frame[have], timeline=fc.timeline, name=f"motor {j + 1}")
                if rig.truth is not None:
                    log.log_series(arm_path("joint", j + 1, "truth"), t_have, rig.truth[idx, j], frame=result.frame[have], timeline=fc.timeline,
                                   name=f"joint {j + 1} true")
        fc.log_note(log, t, result.frame, "frames and joint angles")
    return result


@run_logger
def log_arm_frame(log, frame: int, t_s: float | None, image, link_lines_px, jpeg_quality: int | None = 90, *, timeline: str = TIME) -> None:
    """One frame of an arm with each link's fitted line at ``camera/links/<name>`` (``{name: (2, 2) px or None}``).

    ``t_s`` is on ``timeline`` (``time``, drive clock; ``camera_time``, camera clock), or None: on ``frame`` alone.
    """
    log.log_frame(frame, t_s, image, jpeg_quality=jpeg_quality, timeline=timeline)
    links = {}
    for k, (name, line) in enumerate(link_lines_px.items()):
        pts = as_points_px(line if line is not None and np.all(np.isfinite(line)) else [], f"link {name}")
        links[f"{ARM_LINKS}/{check_name('link', name)}"] = rr.LineStrips2D([pts] if len(pts) >= 2 else [], radii=rr.components.Radius.ui_points(1.5),
                                                                            colors=[PALETTE[k % len(PALETTE)]])
    log.log_at(None if t_s is None else float(t_s), links, frame=int(frame), timeline=timeline)
