"""Safety zones: geometry, F = -K P - C V, the operator pushing out, stability against the sampled loop's eigenvalues, Rerun."""

from __future__ import annotations

import numpy as np
import pytest

from jawgauge.control.safety import (
    LinearZone,
    Operator,
    SphericalZone,
    contact_spectral_radius,
    growing_oscillation,
    simulate_push,
    zone_force,
)
from jawgauge.rerun_log import RunLog, read_rrd, spatial_blueprint
from jawgauge.pipeline.scene import log_moving_point, log_world, log_zone


def test_zone_geometry_and_force():
    s = SphericalZone.from_points((0.1, 0.0, 0.0), (0.1, 0.03, 0.04))
    assert s.radius_m == pytest.approx(0.05)
    P = s.penetration([[0.1, 0.0, 0.07], [0.12, 0.0, 0.0]])
    assert np.allclose(P, [[0, 0, 0.02], [0, 0, 0]])
    line = LinearZone((0, 0, 0), (0, 0, 0.1), tolerance_m=0.001)
    assert np.allclose(line.penetration([[0.003, 0.004, 0.05], [0, 0, -0.01], [0.0005, 0, 0.02]]), [[0.0024, 0.0032, 0], [0, 0, -0.009], [0, 0, 0]])  # a capsule: the tolerance rounds the ends too
    F = zone_force(s, [[0.1, 0.0, 0.07]], [[0.2, 0.0, 0.1]], stiffness_n_per_m=500.0, damping_n_s_per_m=10.0)
    assert np.allclose(F, [[-2.0, 0.0, -10.0 - 1.0]])  # -K P - C V with the whole velocity
    Fn = zone_force(s, [[0.1, 0.0, 0.07]], [[0.2, 0.0, 0.1]], stiffness_n_per_m=500.0, damping_n_s_per_m=10.0, damping="normal")
    assert np.allclose(Fn, [[0.0, 0.0, -11.0]])
    assert np.allclose(zone_force(s, [[0.1, 0, 0]], [[1.0, 1.0, 1.0]], stiffness_n_per_m=500.0, damping_n_s_per_m=10.0), 0.0)


@pytest.mark.parametrize("K", [300.0, 3000.0])
def test_a_steady_push_settles_where_the_springs_in_series_put_it(K):
    zone = LinearZone((0, 0, 0), (0.1, 0, 0))
    op = Operator()
    r = simulate_push(zone, (0.05, 0, 0), (0.05, 0.01, 0), stiffness_n_per_m=K, damping_n_s_per_m=8.0, operator=op, rate_hz=1000.0)
    assert r.final_depth_m == pytest.approx(0.01 * op.stiffness_n_per_m / (op.stiffness_n_per_m + K), rel=0.01)
    assert not growing_oscillation(r)


def test_growing_oscillation_where_the_sampled_loop_is_unstable():
    """Over a sweep at the seed's 100 Hz the simulation grows exactly where the contact loop's eigenvalues leave the unit circle."""
    zone = SphericalZone((0, 0, 0), 0.05)
    agree = 0
    for K in (500.0, 1000.0, 2000.0, 5000.0):
        for C in (0.0, 5.0, 20.0):
            rho = contact_spectral_radius(K, C, rate_hz=100.0)
            if abs(rho - 1.0) < 0.02:
                continue  # too close to the edge for a 3 s run to tell
            r = simulate_push(zone, (0, 0, 0), (0.07, 0, 0), stiffness_n_per_m=K, damping_n_s_per_m=C, rate_hz=100.0)
            assert growing_oscillation(r) == (rho > 1.0), (K, C, rho)
            agree += 1
    assert agree >= 9
    # the same walls are stable at a 1 kHz haptic rate
    assert all(contact_spectral_radius(K, 5.0, rate_hz=1000.0) < 1.0 for K in (500.0, 5000.0))


def test_zones_and_the_hand_in_rerun(tmp_path):
    zone = SphericalZone((0, 0, 0), 0.05)
    r = simulate_push(zone, (0, 0, 0), (0.07, 0, 0), stiffness_n_per_m=800.0, damping_n_s_per_m=10.0, rate_hz=500.0, duration_s=1.0)
    with RunLog(tmp_path / "zones.rrd", blueprint=spatial_blueprint()) as log:
        log_world(log, "camera")
        log_zone(log, "tumour", zone)
        log_zone(log, "insertion", LinearZone((0, 0, 0), (0, 0, 0.1), 0.002))
        log_moving_point(log, "hand", r.t_s, r.position_m, r.force_n)
    data = read_rrd(tmp_path / "zones.rrd")
    assert data["world/zones/tumour"].static["Ellipsoids3D:half_sizes"][0] == pytest.approx([0.05] * 3)
    assert "Capsules3D:lengths" in data["world/zones/insertion"].static
    assert data["world/hand"].rows == len(r.t_s) and data["world/hand/force"].rows == len(r.t_s)


def test_critical_damping_and_the_dynamic_depth_bound():
    """A hand arriving at speed: never deeper than k_h·d·∫|h| + m·v0·max h (+ the one sample it travels before the force starts);
    at critical damping the first term is the static depth, and the ringing contact (C 2) goes beyond the static depth."""
    from jawgauge.control.safety import contact_damping_ratio, critical_damping_n_s_per_m, dynamic_depth_bound_m

    op = Operator()
    K = 300.0
    C = critical_damping_n_s_per_m(K, op)
    assert contact_damping_ratio(K, C, op) == pytest.approx(1.0, abs=1e-9)
    static = 0.02 * op.stiffness_n_per_m / (op.stiffness_n_per_m + K)
    assert dynamic_depth_bound_m(0.02, 0.0, stiffness_n_per_m=K, damping_n_s_per_m=2 * C) == pytest.approx(static, rel=1e-6)  # h >= 0: ∫|h| = 1/(k_h + K)
    zone = SphericalZone((0, 0, 0), 0.05)
    rate = 1000.0
    over = []
    for damping in (2.0, C, 2 * C):
        for reach_s in (0.3, 0.6, 1.5):
            r = simulate_push(zone, (0, 0, 0), (0.07, 0, 0), stiffness_n_per_m=K, damping_n_s_per_m=damping, rate_hz=rate, reach_s=reach_s)
            i0 = int(np.argmax(r.depth_m > 0))
            v0 = float(r.velocity_m_per_s[i0, 0])
            bound = dynamic_depth_bound_m(0.02, v0, stiffness_n_per_m=K, damping_n_s_per_m=damping, operator=op)
            assert r.max_depth_m <= bound + v0 / rate, (damping, reach_s)
            over.append(r.max_depth_m > static + 1e-9)
    assert over[:3] == [True, True, True]  # C 2 (zeta 0.19): beyond the static depth, so the bound is not idle
    assert over[3:] == [True, False, False, False, False, False]  # critical: only the fast arrival (0.3 s) goes beyond it; 2x critical: none
