"""The simulated arm rig of seed 001: control's arm + vision's arm camera → an arm recording folder.

``jawgauge simulate OUT --instrument arm6`` writes a folder of format
``jawgauge-arm/1`` (see ``docs/identification.md``):

=================  ===============================================================
``meta.json``      the true model (nominal + manufacturing errors), the encoder,
                   the hidden effects, the camera's view of the arm, the poses
``frames.csv``     ``frame, t_s``: one frame per static pose (1 s apart)
``frames/``        one PNG per pose (top view of the links)
``motors.csv``     ``frame, motor1_deg … motor6_deg, heldout``: encoder readings at rest
``truth.csv``      ``frame, joint1_deg … joint6_deg``: where the joints really are
``joints.json``    the rig's ``jawgauge-joints/1`` description for ``measure --joints``
``poses_truth.csv``  the poses table a perfect camera would give (true joints, encoder motors)
=================  ===============================================================

The poses are seed §3.2.2's protocol (each joint swept −40…40° in 5° steps, the
others at rest) followed by random validation poses (every joint uniform in
±40°, kept when the arm lies in the frame and clear of itself; ``heldout = 1``).

Examples
--------
>>> import tempfile, pathlib
>>> out = pathlib.Path(tempfile.mkdtemp()) / "arm"
>>> rig = simulate_arm(out, ArmRigSpec(validation_poses=4, video=False))
>>> len(rig.motors), int(rig.heldout.sum())
(106, 4)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..control.arm import ArmConfig, parse_arm_effect, random_joint_angles_deg, simulate_poses
from ..control.wire import protocol_joint_angles_deg
from ..frames import write_image_folder
from ..io import InputError, atomic_directory, check_rows, read_csv_columns, read_json, write_csv, write_json
from ..poses import JOINT_COLUMNS, MOTOR_COLUMNS, PosesTable, write_poses_csv
from ..vision.arm_render import ArmView, frame_fits, render_arm
from ..vision.joints import joints_config_for

__all__ = ["ARM_FORMAT", "ArmRigSpec", "ArmRig", "simulate_arm", "load_arm_rig", "is_arm_rig"]

ARM_FORMAT = "jawgauge-arm/1"


@dataclass(frozen=True)
class ArmRigSpec:
    """What to simulate: the arm (its errors drawn from ``seed``), the effects, the poses, the camera."""

    seed: int = 0
    error_mm: float = 0.1
    effects: tuple = ()
    range_deg: float = 40.0
    step_deg: float = 5.0
    validation_poses: int = 50
    encoder_step_deg: float = 0.01
    servo_error_deg: float = 0.005
    video: bool = True
    view: ArmView = dataclasses.field(default_factory=ArmView)

    def __post_init__(self):
        object.__setattr__(self, "effects", tuple(e if isinstance(e, tuple) else parse_arm_effect(e) for e in self.effects))
        if not (0 < self.step_deg <= self.range_deg):
            raise InputError(None, f"--step-deg {self.step_deg} does not fit the range ±{self.range_deg}", "give a step between 0 and the range")
        if self.validation_poses < 0:
            raise InputError(None, "--validation-poses is negative", "give 0 or more")

    def arm(self) -> ArmConfig:
        return ArmConfig.seeded(self.seed, error_mm=self.error_mm, effects=self.effects,
                                encoder_step_deg=self.encoder_step_deg, servo_error_deg=self.servo_error_deg)


@dataclass(frozen=True)
class ArmRig:
    """An arm recording folder, loaded: per pose the frame number, encoder motors, true joints, heldout flag."""

    path: Path
    meta: dict
    frame: np.ndarray
    motors: np.ndarray
    heldout: np.ndarray
    truth: np.ndarray | None


def _targets(spec: ArmRigSpec, rng) -> tuple[np.ndarray, np.ndarray]:
    proto = protocol_joint_angles_deg(spec.range_deg, spec.step_deg)
    picked = []
    tries = 0
    while len(picked) < spec.validation_poses:
        q = random_joint_angles_deg(1, rng, range_deg=spec.range_deg)[0]
        tries += 1
        if frame_fits(q, spec.view, margin_px=8.0):
            picked.append(q)
        if tries > 200 * max(spec.validation_poses, 1):
            raise InputError(None, "random poses of the arm do not fit the image", "enlarge --image-size or lower --range-deg")
    val = np.array(picked).reshape(-1, 6)
    return np.vstack([proto, val]), np.r_[np.zeros(len(proto), bool), np.ones(len(val), bool)]


def simulate_arm(out, spec: ArmRigSpec = ArmRigSpec(), *, overwrite: bool = False, show_progress=None) -> ArmRig:
    """Simulate the arm rig into ``out`` (a new folder, written whole or not at all)."""
    rng = np.random.default_rng([spec.seed, 7])
    pose_rng, servo_rng, noise_rng = rng.spawn(3)
    targets, heldout = _targets(spec, pose_rng)
    arm = spec.arm()
    joints, motors, _ = simulate_poses(targets, arm, servo_rng)
    frames = np.arange(len(targets))
    meta = {
        "format": ARM_FORMAT, "generator": f"jawgauge {__version__} simulate --instrument arm6", "instrument": "arm6",
        "synthetic": True, "seed": spec.seed,
        "notes": "Seed 001's arm: one frame per static pose; motors.csv holds the encoder readings at rest, truth.csv the true joint angles.",
        "arm": arm.to_dict(), "view": spec.view.to_dict(),
        "poses": {"protocol": int((~heldout).sum()), "validation": int(heldout.sum()), "range_deg": spec.range_deg, "step_deg": spec.step_deg,
                  "order": "visited row by row from rest; the motors move straight from one pose to the next"},
    }
    path = Path(out)
    with atomic_directory(path, overwrite=overwrite) as tmp:
        write_json(tmp / "meta.json", meta)
        write_csv(tmp / "frames.csv", {"frame": frames, "t_s": frames.astype(float)})
        write_csv(tmp / "motors.csv", {"frame": frames, **{c: motors[:, j] for j, c in enumerate(MOTOR_COLUMNS)}, "heldout": heldout.astype(np.int64)},
                  formats={c: "%.6f" for c in MOTOR_COLUMNS})
        write_csv(tmp / "truth.csv", {"frame": frames, **{c: joints[:, j] for j, c in enumerate(JOINT_COLUMNS)}}, formats={c: "%.9f" for c in JOINT_COLUMNS})
        write_json(tmp / "joints.json", joints_config_for(spec.view).to_dict())
        write_poses_csv(tmp / "poses_truth.csv", PosesTable(joints, motors, heldout=heldout))
        if spec.video:
            write_image_folder(tmp / "frames", (render_arm(q, spec.view, noise_rng) for q in joints), frames, show_progress=show_progress)
        else:
            (tmp / "frames.csv").unlink()
    return load_arm_rig(path)


def is_arm_rig(path) -> bool:
    """Whether ``path`` is a folder with a ``jawgauge-arm/1`` meta.json."""
    p = Path(path) / "meta.json"
    if not p.is_file():
        return False
    try:
        return read_json(p).get("format") == ARM_FORMAT
    except InputError:
        return False


def load_arm_rig(path) -> ArmRig:
    """Load an arm recording folder's meta.json, motors.csv and (if present) truth.csv, strictly."""
    path = Path(path)
    meta = read_json(path / "meta.json")
    if meta.get("format") != ARM_FORMAT:
        raise InputError(path / "meta.json", f"format is {meta.get('format')!r}, not {ARM_FORMAT!r}", "point to a folder made by `jawgauge simulate --instrument arm6`")
    c = read_csv_columns(path / "motors.csv", ("frame",) + MOTOR_COLUMNS, ("heldout",), integer=("frame", "heldout"), increasing="frame")
    held = c.get("heldout", np.zeros(len(c["frame"]), np.int64))
    check_rows(path / "motors.csv", ~np.isin(held, (0, 1)), "heldout is not 0 or 1", "write heldout as 0 or 1")
    truth = None
    if (path / "truth.csv").is_file():
        t = read_csv_columns(path / "truth.csv", ("frame",) + JOINT_COLUMNS, integer=("frame",), increasing="frame")
        if not np.array_equal(t["frame"], c["frame"]):
            raise InputError(path / "truth.csv", "truth.csv's frames differ from motors.csv's", "write one row per pose in both, in the same order")
        truth = np.column_stack([t[k] for k in JOINT_COLUMNS])
    return ArmRig(path, meta, c["frame"], np.column_stack([c[k] for k in MOTOR_COLUMNS]), held.astype(bool), truth)
