"""The track-markers step: frames → ArUco markers' poses per frame → the trajectory CSV (and a Rerun recording).

Examples
--------
>>> import tempfile, pathlib, cv2, numpy as np
>>> from jawgauge.vision.camera import CameraModel
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> marker = cv2.aruco.generateImageMarker(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50), 5, 60)
>>> for n in range(2):
...     img = np.full((160, 200), 255, np.uint8); img[40:100, 60 + n:120 + n] = marker
...     _ = cv2.imwrite(str(d / f"{n:06d}.png"), img)
>>> cam = CameraModel.ideal((200, 160), 300.0)
>>> track = track_input(d, cam, MarkerConfig(size_m=0.03), fps=10.0, out=d.parent / (d.name + "_traj.csv"), show_progress=False)
>>> track.marker_id.tolist(), track.ok.tolist()
([5, 5], [True, True])
>>> round(float(track.position_m[1, 0] - track.position_m[0, 0]) * 1e3, 2)   # one pixel at 0.15 m and f = 300 px
0.5
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from ..frames import open_source
from ..io import InputError
from ..rerun_log import (CAMERA_MARKERS, MARKERS, TIME, WORLD_PATHS, FrameClock, as_points_px, as_times, marker_path, open_run_log, run_logger,
                         spatial_blueprint, viewer_image)
from ..vision.camera import CameraModel
from ..vision.markers import NO_MARKER_FIX, MarkerConfig, MarkerTrack, NoMarkerError, suggest_dictionaries, track_markers
from .scene import log_world

__all__ = ["track_input", "MarkerConfig", "log_marker_outlines", "log_marker_track"]


def track_input(path, camera: CameraModel, config: MarkerConfig = MarkerConfig(), *, fps: float | None = None, frame_ref: str = "camera",
                out=None, rrd=None, show_progress: bool | None = None) -> MarkerTrack:
    """Track the markers of a recording folder, video or image folder; write ``out`` (the trajectory CSV) and,
    with ``rrd``, a Rerun recording of the frames with the marker outlines and the 3-D poses and paths.

    ``frame_ref="plane"`` expresses the poses in the frame of the camera model's joint plane (a board).
    """
    if frame_ref not in ("camera", "plane"):
        raise ValueError(f"frame_ref must be 'camera' or 'plane', not {frame_ref!r}")
    if frame_ref == "plane" and camera.plane_rvec is None:
        raise InputError(None, "--frame plane needs a joint plane in the camera model ('plane' in camera.json)",
                         "measure the board's pose with jawgauge calibrate --camera camera.json --plane-image IMG, or use --frame camera")
    source = open_source(Path(path), fps=fps)
    fc = FrameClock.of(source.path)  # the drive clock with a recording's sync.json, else camera_time (or frame alone)
    with open_run_log(rrd, recording_name=f"track-markers {Path(path).name}", blueprint=spatial_blueprint(timeline=fc.panel_timeline)) as log:
        log_world(log, frame_ref, camera_matrix=camera.K, image_size=camera.image_size)

        def log_one(n, t, image, detections):
            t_log = fc.seconds(t)
            t_log = None if t_log is None else float(t_log)
            log.log_frame(n, t_log, viewer_image(image), timeline=fc.timeline)
            log_marker_outlines(log, n, t_log, [d.marker_id for d in detections], [d.corners_px for d in detections], timeline=fc.timeline)

        try:
            track = track_markers(source, camera, config, path=source.path, total=source.n_frames, show_progress=show_progress,
                                  on_frame=log_one if rrd is not None else None)
        except NoMarkerError as exc:
            raise _with_suggestion(exc, source, config) from None
        if frame_ref == "plane":
            track = track.in_plane(camera)
        t = fc.seconds(track.time_s)
        for mid in track.ids:
            mine = track.marker_id == mid
            log_marker_track(log, mid, None if t is None else t[mine], track.frame[mine], track.position_m[mine], track.rvec[mine],
                             size_m=config.size_m, timeline=fc.timeline)
        fc.log_note(log, t, track.frame, "frames and marker poses")
        log.log_text(f"track-markers: {track.summary()}", t_s=None if t is None or not len(t) else float(t[-1]),
                     frame=int(track.frame[-1]) if len(track.frame) else None, timeline=fc.timeline)
    if out is not None:
        track.to_csv(out)
    return track


def _with_suggestion(exc: NoMarkerError, source, config: MarkerConfig) -> InputError:
    """The no-marker error, with the dictionaries whose markers the first, middle and last frames do show."""
    n = len(source)
    rows = sorted({0, n // 2, max(n - 1, 0)}) if n else [0]
    try:
        found = suggest_dictionaries(img for _, _, img in source.sample(rows))
    except InputError:
        found = {}
    if not found:
        return InputError(exc.path, exc.problem, NO_MARKER_FIX.format(dictionary="--dict", ids="--ids"), line=exc.line)
    names = "; ".join(f"{name} (ids {ids})" for name, ids in found.items())
    return InputError(exc.path, exc.problem + f"; the frames do show markers of {names}",
                      f"pass --dict with the printed marker's dictionary (one of the family found, e.g. {next(iter(found))})", line=exc.line)


@run_logger
def log_marker_outlines(log, frame: int, t_s: float | None, ids, corners_px, *, timeline: str = TIME) -> None:
    """The detected markers' outlines on the camera frame (closed quadrilaterals, labelled by id), at ``t_s`` on ``timeline``
    (``time``, drive clock; ``camera_time``, camera clock; None: on ``frame`` alone)."""
    quads = [np.vstack([as_points_px(c, "corners_px"), as_points_px(c[:1], "corners_px")]) for c in np.asarray(corners_px, float).reshape(-1, 4, 2)]
    log.log_at(None if t_s is None else float(t_s), {CAMERA_MARKERS: rr.LineStrips2D(quads, labels=[str(int(i)) for i in ids], colors=[(255, 64, 160)],
                                                            radii=rr.components.Radius.ui_points(1.5))}, frame=int(frame), timeline=timeline)


@run_logger
def log_marker_track(log, marker_id: int, t_s, frame, position_m, rvec, *, size_m: float, timeline: str = TIME) -> None:
    """One marker's poses: its axes and square at ``world/markers/<id>`` (ok frames only), its path as a
    static line at ``world/paths/<id>``, and its x, y, z over time at ``markers/<id>/position``.

    ``t_s`` is on ``timeline`` (``time``, drive clock; ``camera_time``, camera clock), or None: on ``frame`` alone.
    """
    from scipy.spatial.transform import Rotation

    t = None if t_s is None else as_times(t_s, "log_marker_track")
    pos = np.asarray(position_m, float).reshape(-1, 3)
    rv = np.asarray(rvec, float).reshape(-1, 3)
    ok = np.all(np.isfinite(pos), axis=1) & np.all(np.isfinite(rv), axis=1)
    if not np.any(ok):
        return
    entity = marker_path(marker_id)
    h = 0.5 * float(size_m)
    log.log_static(entity + "/square", rr.LineStrips3D([[[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0], [-h, h, 0]]], colors=[(255, 64, 160)]))
    log.log_static(entity, rr.TransformAxes3D(axis_length=2.0 * h))
    frames = np.asarray(frame)[ok]
    quat = Rotation.from_rotvec(rv[ok]).as_quat()  # x, y, z, w: Rerun's order
    t_ok = None if t is None else t[ok]
    log.send_columns(entity, t_ok, rr.Transform3D.columns(translation=pos[ok], quaternion=quat), frame=frames, timeline=timeline)
    log.log_static(f"{WORLD_PATHS}/{int(marker_id)}", rr.LineStrips3D([pos[ok]], colors=[(255, 64, 160)], labels=[f"marker {int(marker_id)}"]))
    series = f"{MARKERS}/{int(marker_id)}/position"
    log.log_series_names(series, ["x", "y", "z"], [(230, 85, 13), (49, 163, 84), (49, 130, 189)])
    log.send_columns(series, t_ok, rr.Scalars.columns(scalars=pos[ok]), frame=frames, timeline=timeline)
