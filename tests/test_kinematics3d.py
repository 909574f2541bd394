"""The hybrid arm's 3-D kinematics against the independent products-of-exponentials implementation; the DLS inverse.

Tolerances: the two forward kinematics differ only by rounding (≈ 1e-16 of a
250 mm arm, over ~20 products: ≈ 1e-12 mm); the issue's target is 1e-9 m =
1e-6 mm, asserted as such. The bisection of validation's wire inverse stops at
1e-13° (250 mm × 1e-13·π/180 ≈ 4e-13 mm).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from jawgauge.control.kinematics3d import (
    HOME_JOINTS_DEG,
    HybridArm,
    motor_commands_deg,
    position_jacobian,
    round_trip_error_mm,
    solve_position,
    tip_from_motors_mm,
    tip_position_mm,
)
from jawgauge.control.wire import WireModel
from jawgauge.validation import arm3d

ARM = HybridArm()
REPO = Path(__file__).resolve().parents[1]


def _poses(n, seed):
    q = np.random.default_rng(seed).uniform(-40.0, 40.0, (n, 6))
    q[:4, 4:] = np.array([[1e-9, -1e-9], [1e-5, 0.0], [0.0, 3e-4], [-2e-3, 2e-3]])  # straight and nearly straight wrist sections: the series
    return q


def test_forward_kinematics_agrees_with_the_independent_implementation_to_1e9_m():
    q = _poses(300, 0)
    ours = tip_position_mm(q, ARM)
    theirs = np.array([arm3d.tip_mm(row) for row in q])
    assert np.max(np.linalg.norm(ours - theirs, axis=1)) < 1e-6  # 1e-9 m
    # the orientation too (each column a unit vector: differences are rounding)
    T = np.array(arm3d.pose(q[7]))
    from jawgauge.control.kinematics3d import end_pose
    assert np.allclose(end_pose(q[7], ARM), T, atol=1e-9)


def test_motor_angles_to_tip_agree_through_both_wire_models():
    q = _poses(60, 1)
    motors = motor_commands_deg(q, ARM)
    for m, row in zip(motors, q):
        assert np.linalg.norm(tip_from_motors_mm(m, ARM) - np.array(arm3d.tip_from_motors_mm(m))) < 1e-6
        assert np.linalg.norm(tip_from_motors_mm(m, ARM) - tip_position_mm(row, ARM)) < 1e-6
    # a wire model with other levers moves the tip, in both implementations alike
    other = HybridArm(wire=WireModel.nominal().replace(h3=2.3, r=0.85))
    m = motor_commands_deg(q[5], ARM)
    p_other = tip_from_motors_mm(m, other)
    assert np.linalg.norm(p_other - tip_position_mm(q[5], ARM)) > 0.1
    assert np.linalg.norm(p_other - np.array(arm3d.tip_from_motors_mm(m, other.wire.to_dict()))) < 1e-6


def test_jacobian_matches_central_differences():
    h = 1e-6  # rad: truncation h²·|p'''| ≈ 2.5e-10 mm, rounding 250 mm·1e-16/h ≈ 2.5e-8 mm per rad
    for row in _poses(12, 2):
        J = position_jacobian(row, ARM)
        for i in range(6):
            d = np.zeros(6)
            d[i] = math.degrees(h)
            num = (tip_position_mm(row + d, ARM) - tip_position_mm(row - d, ARM)) / (2 * h)
            assert np.allclose(J[:, i], num, atol=1e-6)


def test_the_rotary_joint_turns_the_tip_about_the_arms_axis():
    q = np.array([0.0, 12.0, -18.0, 25.0, 14.0, -9.0])
    p0 = tip_position_mm(q, ARM)
    q2 = q.copy()
    q2[0] = 30.0
    p1 = tip_position_mm(q2, ARM)
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    assert np.allclose(p1, [p0[0], c * p0[1] - s * p0[2], s * p0[1] + c * p0[2]], atol=1e-9)


def test_inverse_round_trip_reaches_every_reachable_point():
    # targets made by the forward kinematics are in the workspace by construction; started from home
    q = np.random.default_rng(3).uniform(-25.0, 25.0, (25, 6))
    err = round_trip_error_mm(q, ARM)
    assert np.all(np.isfinite(err)) and np.max(err) < 1e-6


def test_inverse_reports_the_workspace_and_singularities():
    far = solve_position([400.0, 0.0, 0.0], HOME_JOINTS_DEG, ARM)
    assert far.status == "out of workspace" and not far.reached
    assert np.linalg.norm(far.position_mm) <= ARM.reach_mm + 1e-9
    # a point the arm reaches only stretched straight: reached, but singular (no motion along x there)
    stretched = solve_position([ARM.reach_mm - 1e-4, 0.0, 0.0], [0, 0, 1.0, -1.0, 1.0, 1.0], ARM, max_iter=500, tol_mm=1e-3)
    assert stretched.singular and stretched.min_singular_mm_per_rad < 5.0
    # a point beyond the joint limits (the arm turned back on itself) is out of workspace, joints at their limits
    back = solve_position([100.0, 0.0, 0.0], HOME_JOINTS_DEG, ARM, max_iter=300)
    assert back.status == "out of workspace" and any(back.at_limit)
    assert np.all(np.abs(back.joint_deg) <= ARM.joint_limit_deg + 1e-9)
    ok = solve_position(tip_position_mm([0, 5, 10, -20, 15, -10], ARM), HOME_JOINTS_DEG, ARM)
    assert ok.status == "ok" and ok.error_mm < 1e-7


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="rows of 6"):
        tip_position_mm([0.0] * 5, ARM)
    with pytest.raises(ValueError, match="finite"):
        solve_position([np.nan, 0, 0], HOME_JOINTS_DEG, ARM)
    with pytest.raises(ValueError, match="7 positive link lengths"):
        HybridArm(link_lengths_mm=(1.0, 2.0))


def test_the_independent_implementation_imports_no_project_code():
    text = (REPO / "validation" / "arm3d.py").read_text()
    imports = [line for line in text.splitlines() if line.lstrip().startswith(("import ", "from "))]
    assert imports and not any("control" in line or "jawgauge" in line or "numpy" in line for line in imports)
