"""The 3-D scene of a run (``world``) in its run log: its axes and the camera, a point moving in it, safety zones.

Shared by the 3-D steps: ``track-markers`` (the camera), ``repeatability`` (the
tracked point), and the safety zones of :mod:`jawgauge.control.safety`. Each
function takes the run log first (:class:`jawgauge.rerun_writer.RunLog`).

Examples
--------
>>> import numpy as np, tempfile, pathlib
>>> from jawgauge.rerun_log import RunLog, read_rrd, spatial_blueprint
>>> out = pathlib.Path(tempfile.mkdtemp()) / "scene.rrd"
>>> with RunLog(out, blueprint=spatial_blueprint()) as log:
...     log_world(log, "camera")
...     log_moving_point(log, "hand", [0.0, 0.1], [[0, 0, 0.3], [0, 0.01, 0.3]])
>>> read_rrd(out)["world/hand"].rows
2
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from ..rerun_paths import TIME, WORLD, WORLD_CAMERA, WORLD_ZONES, check_name
from ..rerun_writer import as_points_m, as_times, run_logger

__all__ = ["log_world", "log_zone", "log_moving_point"]


@run_logger
def log_world(log, frame_ref: str = "camera", *, camera_matrix=None, image_size=None) -> None:
    """The 3-D scene's axes, once: OpenCV's camera axes (x right, y down, z forward) or the
    joint plane's (z towards the camera); with ``camera_matrix`` the camera's frustum at the origin."""
    if frame_ref not in ("camera", "plane"):
        raise ValueError(f"frame_ref must be 'camera' or 'plane', not {frame_ref!r}")
    log.log_static(WORLD, rr.ViewCoordinates.RDF if frame_ref == "camera" else rr.ViewCoordinates.RUB)
    if camera_matrix is not None and frame_ref == "camera":
        log.log_static(WORLD_CAMERA, rr.Pinhole(image_from_camera=np.asarray(camera_matrix, float), resolution=list(image_size),
                                                image_plane_distance=0.05))


@run_logger
def log_zone(log, name: str, zone) -> None:
    """A safety zone (static, ``world/zones/<name>``): a sphere, or a segment as a capsule of its tolerance."""
    path = f"{WORLD_ZONES}/{check_name('zone name', name)}"
    if hasattr(zone, "radius_m"):
        log.log_static(path, rr.Ellipsoids3D(centers=[zone.centre_m], radii=[zone.radius_m], colors=[(49, 163, 84, 80)], fill_mode="MajorWireframe"))
        return
    a, b = np.asarray(zone.a_m, float), np.asarray(zone.b_m, float)
    axis = (b - a) / np.linalg.norm(b - a)
    z = np.array([0.0, 0.0, 1.0])
    turn = np.cross(z, axis)
    angle = float(np.arctan2(np.linalg.norm(turn), z @ axis))
    rot = rr.RotationAxisAngle(axis=turn / np.linalg.norm(turn) if np.linalg.norm(turn) > 1e-12 else [1.0, 0.0, 0.0], radians=angle)
    log.log_static(path, rr.Capsules3D(lengths=[float(np.linalg.norm(b - a))], radii=[max(float(zone.tolerance_m), 1e-4)], translations=[a],
                                       rotation_axis_angles=[rot], colors=[(49, 163, 84, 80)]))


@run_logger
def log_moving_point(log, name: str, t_s, position_m, force_n=None, *, frame=None, timeline: str = TIME) -> None:
    """A point moving over time (``world/<name>``, e.g. ``hand``), its path (static, ``world/<name>/path``)
    and, with ``force_n``, the force on it as arrows (``world/<name>/force``, 1 mm per newton).

    ``t_s`` is on ``timeline``: ``time`` (drive clock) or, where no drive clock is known,
    ``camera_time`` (camera clock); with ``frame`` the rows are on ``frame`` too.
    """
    t = as_times(t_s, "log_moving_point")
    pos = as_points_m(position_m, "position_m")
    entity = f"{WORLD}/{check_name('point name', name)}"
    log.send_columns(entity, t, rr.Points3D.columns(positions=pos), frame=frame, timeline=timeline)
    log.log_static(entity + "/path", rr.LineStrips3D([pos], colors=[(230, 85, 13)]))
    if force_n is not None:
        f = as_points_m(force_n, "force_n") * 1e-3
        log.send_columns(entity + "/force", t, rr.Arrows3D.columns(origins=pos, vectors=f), frame=frame, timeline=timeline)
