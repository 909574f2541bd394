"""The Rerun entity-path contract: timelines, entity paths, the paths a run promises (docs/rerun.md).

Only names live here, no logging: :mod:`jawgauge.rerun_writer` writes, the
front door's steps log their own data under these paths, :mod:`jawgauge.rerun_reader`
reads them back.

What is logged where
--------------------
=========================  ========================================  =================
entity path                what                                      timelines
=========================  ========================================  =================
``camera/image``           the frame, JPEG-encoded by default        time, frame
``camera/edge_points``     sub-pixel edge points (px)                time, frame
``camera/edge_line``       the fitted line (px)                      time, frame
``jaw/angle``              measured jaw angle (deg)                  time (+ frame)
``jaw/sigma``              its 1-sigma estimate (deg)                time (+ frame)
``jaw/truth``              simulator's true jaw angle (deg)          time
``drive/motor_angle``      jaw-equivalent motor angle (deg)          time
``drive/current``          motor current (A)                         time
``drive/command``          commanded angle (deg)                     time
``drive/expected``         expected angle theta_e (deg), optional    time
``control/stage``          movement stage from the classifier        time
``control/stage/<label>``  other stage sources, e.g. ``true``        time
``control/compensation``   feedforward compensation theta_f (deg)    time
``eval/cycle_error``       per-cycle MAE, one series per compensator time (cycle end)
``diagnosis/<ch>/before``  residual of the baseline model            time
``diagnosis/<ch>/after``   residual once the named effect is added   time
``log``                    text messages                             time
``camera/links/<name>``    an arm link's fitted line (px)            time, frame
``arm/joint/<k>``          measured joint angle k (deg)              time, frame
``arm/joint/<k>/truth``    simulator's true joint angle k (deg)      time, frame
``arm/motor/<k>``          motor angle k at rest (deg)               time, frame
``identify/<k>/before``    motor k's residual, nominal model (deg)   frame
``identify/<k>/after``     motor k's residual, identified (deg)      frame
``camera/markers``         ArUco marker outlines (px)                time, frame
``world``                  3-D: marker poses and paths, targets,     static, time,
                           safety zones, the hand (m)                frame
``markers/<id>/position``  a marker's x, y, z (m)                    time (+ frame)
``tremor/<col>/<which>``   a filter's ``input`` and ``output``       time
=========================  ========================================  =================

Where no drive clock is known (``measure``, ``measure --joints`` and
``track-markers`` of a video, an image folder or a recording without ``sync.json``;
``repeatability``; a recording's frames with neither a ``sync.json`` nor a simulator's
true clock), the ``camera/*`` rows and what was measured on them (``jaw/*``,
``arm/*``, ``markers/*``, ``world/markers/*``, the tracked ``world/<name>``) are on
``camera_time`` (camera clock, seconds) and ``frame`` instead (``frame`` alone for an
input without times): ``time`` only ever holds drive-clock seconds
(:class:`jawgauge.rerun_recording.FrameClock` decides).

An arm's run (seed 001) has one frame per static pose: ``frame`` is the pose
(``identify``: the poses table's row, on ``frame`` alone, since a pose has no time)

Examples
--------
>>> stage_path("true"), residual_path("angle", "after")
('control/stage/true', 'diagnosis/angle/after')
"""

from __future__ import annotations

import re

__all__ = [
    "TIME",
    "FRAME",
    "CAMERA_TIME",
    "CAMERA",
    "CAMERA_IMAGE",
    "CAMERA_EDGE_POINTS",
    "CAMERA_EDGE_LINE",
    "JAW_ANGLE",
    "JAW_SIGMA",
    "JAW_TRUTH",
    "DRIVE_MOTOR_ANGLE",
    "DRIVE_CURRENT",
    "DRIVE_COMMAND",
    "DRIVE_EXPECTED",
    "CONTROL_STAGE",
    "CONTROL_STAGE_TRUE",
    "CONTROL_COMPENSATION",
    "EVAL_CYCLE_ERROR",
    "COMPENSATORS",
    "DIAGNOSIS",
    "TEXT_LOG",
    "CONTRACT_PATHS",
    "PIXEL_CENTRE_OFFSET_PX",
    "ARM_LINKS",
    "ARM_JOINT",
    "ARM_MOTOR",
    "IDENTIFY",
    "CAMERA_MARKERS",
    "WORLD",
    "WORLD_CAMERA",
    "WORLD_MARKERS",
    "WORLD_PATHS",
    "WORLD_TARGETS",
    "WORLD_ZONES",
    "MARKERS",
    "TREMOR",
    "check_name",
    "path_safe",
    "stage_path",
    "residual_path",
    "arm_path",
    "marker_path",
]

# ----------------------------------------------------------------- timelines
TIME = "time"  # drive clock, seconds (duration timeline)
FRAME = "frame"  # camera frame number (sequence timeline)
#: camera clock, seconds (duration timeline): only where no drive clock is known (``measure``, ``measure --joints``,
#: ``track-markers`` without a ``sync.json``, ``repeatability``, a recording's frames before any sync); never mixed into ``time``
CAMERA_TIME = "camera_time"

# -------------------------------------------------------------- entity paths
CAMERA = "camera"
CAMERA_IMAGE = "camera/image"
CAMERA_EDGE_POINTS = "camera/edge_points"
CAMERA_EDGE_LINE = "camera/edge_line"
JAW_ANGLE = "jaw/angle"
JAW_SIGMA = "jaw/sigma"
JAW_TRUTH = "jaw/truth"
DRIVE_MOTOR_ANGLE = "drive/motor_angle"
DRIVE_CURRENT = "drive/current"
DRIVE_COMMAND = "drive/command"
DRIVE_EXPECTED = "drive/expected"
CONTROL_STAGE = "control/stage"
CONTROL_STAGE_TRUE = "control/stage/true"
CONTROL_COMPENSATION = "control/compensation"
EVAL_CYCLE_ERROR = "eval/cycle_error"
DIAGNOSIS = "diagnosis"
TEXT_LOG = "log"
ARM_LINKS = "camera/links"
ARM_JOINT = "arm/joint"
ARM_MOTOR = "arm/motor"
IDENTIFY = "identify"
CAMERA_MARKERS = "camera/markers"
WORLD = "world"  # 3-D: the camera's frame (OpenCV axes) or the joint plane's
WORLD_CAMERA = "world/camera"
WORLD_MARKERS = "world/markers"
WORLD_PATHS = "world/paths"
WORLD_TARGETS = "world/targets"
WORLD_ZONES = "world/zones"
MARKERS = "markers"
TREMOR = "tremor"

#: The compensators of an evaluation, in their order: the series of ``eval/cycle_error`` (the uncompensated
#: baseline ``none`` first). ``jawgauge.control.compensate`` builds them under these names.
COMPENSATORS = ("none", "svm", "oracle", "inverse")

#: The paths docs/rerun.md promises in every run that has the matching data.
CONTRACT_PATHS = (
    CAMERA_IMAGE,
    CAMERA_EDGE_POINTS,
    CAMERA_EDGE_LINE,
    JAW_ANGLE,
    JAW_TRUTH,
    DRIVE_MOTOR_ANGLE,
    DRIVE_CURRENT,
    DRIVE_COMMAND,
    CONTROL_STAGE,
    EVAL_CYCLE_ERROR,
)

#: Added to OpenCV pixel coordinates so they land on the same pixel in Rerun.
PIXEL_CENTRE_OFFSET_PX = 0.5

_NAME_RE = re.compile(r"^[A-Za-z0-9_\-]+$")
_UNSAFE_NAME_RE = re.compile(r"[^A-Za-z0-9_\-]")


def check_name(kind: str, name: str) -> str:
    """``name``, if it may be one part of an entity path (letters, digits, '_', '-'); else ValueError naming ``kind``."""
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise ValueError(f"{kind} {name!r} must be letters, digits, '_' or '-' (it becomes part of an entity path)")
    return name


def path_safe(name: str, empty: str) -> str:
    """``name`` with every character outside letters, digits, '_' and '-' replaced by '_' (``empty`` if nothing is left).

    Examples
    --------
    >>> path_safe("run 3/a.csv", "run"), path_safe("", "run")
    ('run_3_a_csv', 'run')
    """
    return _UNSAFE_NAME_RE.sub("_", name) or empty


def stage_path(label: str = "svm") -> str:
    """Entity path for a movement-stage series: the classifier's ``svm`` is ``control/stage``.

    Examples
    --------
    >>> stage_path("svm"), stage_path("true")
    ('control/stage', 'control/stage/true')
    """
    label = check_name("stage label", label)
    return CONTROL_STAGE if label == "svm" else f"{CONTROL_STAGE}/{label}"


def residual_path(channel: str, which: str) -> str:
    """Entity path of a diagnosis residual, ``diagnosis/<channel>/<before|after>``.

    Examples
    --------
    >>> residual_path("angle", "before")
    'diagnosis/angle/before'
    """
    if which not in ("before", "after"):
        raise ValueError(f"residual must be 'before' or 'after', not {which!r}")
    return f"{DIAGNOSIS}/{check_name('residual channel', channel)}/{which}"


def arm_path(kind: str, k: int, which: str = "") -> str:
    """Entity path of an arm series: ``arm/joint/3``, ``arm/joint/3/truth``, ``arm/motor/3``, ``identify/3/after``.

    Examples
    --------
    >>> arm_path("joint", 3, "truth"), arm_path("identify", 2, "before")
    ('arm/joint/3/truth', 'identify/2/before')
    """
    base = {"joint": ARM_JOINT, "motor": ARM_MOTOR, "identify": IDENTIFY}[kind]
    return f"{base}/{int(k)}" + (f"/{check_name('series', which)}" if which else "")


def marker_path(marker_id: int) -> str:
    """The 3-D entity of a marker's pose, ``world/markers/<id>``.

    Examples
    --------
    >>> marker_path(7)
    'world/markers/7'
    """
    if int(marker_id) != marker_id or marker_id < 0:
        raise ValueError(f"marker id {marker_id!r} must be a non-negative integer")
    return f"{WORLD_MARKERS}/{int(marker_id)}"
