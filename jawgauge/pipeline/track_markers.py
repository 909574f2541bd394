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

from ..frames import open_source
from ..io import InputError
from ..rerun_log import open_run_log, spatial_blueprint, viewer_image
from ..vision.camera import CameraModel
from ..vision.markers import MarkerConfig, MarkerTrack, NoMarkerError, suggest_dictionaries, track_markers

__all__ = ["track_input", "MarkerConfig"]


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
    with open_run_log(rrd, recording_name=f"track-markers {Path(path).name}", blueprint=spatial_blueprint()) as log:
        log.log_world(frame_ref, camera_matrix=camera.K, image_size=camera.image_size)

        def log_one(n, t, image, detections):
            t_log = t if np.isfinite(t) else float(n)
            log.log_frame(n, t_log, viewer_image(image))
            log.log_marker_outlines(n, t_log, [d.marker_id for d in detections], [d.corners_px for d in detections])

        try:
            track = track_markers(source, camera, config, path=source.path, total=source.n_frames, show_progress=show_progress,
                                  on_frame=log_one if rrd is not None else None)
        except NoMarkerError as exc:
            raise _with_suggestion(exc, source, config) from None
        if frame_ref == "plane":
            track = track.in_plane(camera)
        t = np.where(np.isfinite(track.time_s), track.time_s, track.frame.astype(float))
        for mid in track.ids:
            mine = track.marker_id == mid
            log.log_marker_track(mid, t[mine], track.frame[mine], track.position_m[mine], track.rvec[mine], size_m=config.size_m)
        log.log_text(f"track-markers: {track.summary()}")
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
        return exc
    names = "; ".join(f"{name} (ids {ids})" for name, ids in found.items())
    return InputError(exc.path, exc.problem + f"; the frames do show markers of {names}",
                      f"pass --dict with the printed marker's dictionary (one of the family found, e.g. {next(iter(found))})", line=exc.line)
