"""Seed 001's wire model: forward and inverse, Jacobians, Table 1, rank 17, checked against a second implementation."""

from __future__ import annotations

import numpy as np
import pytest

from jawgauge.control.wire import (
    PARAMETER_NAMES,
    TABLE5_NOMINAL_MM,
    WireModel,
    coupling_table,
    jacobian_rank,
    joint_jacobian,
    motor_angles_deg,
    parameter_jacobian,
    protocol_joint_angles_deg,
    ratio_groups,
)
from jawgauge.io import InputError
from jawgauge.validation import arm_poses


def _poses(n=60, seed=0, lim=40.0):
    return np.random.default_rng(seed).uniform(-lim, lim, (n, 6))


def _perturbed(seed=1):
    nom = WireModel.nominal().vector
    return WireModel(tuple(nom + np.random.default_rng(seed).uniform(-0.1, 0.1, nom.size)))


def test_table5_nominal_is_the_papers():
    assert TABLE5_NOMINAL_MM == arm_poses.SEED_TABLE5_MM
    assert tuple(TABLE5_NOMINAL_MM) == PARAMETER_NAMES and len(PARAMETER_NAMES) == 19


def test_forward_agrees_with_the_independent_implementation():
    m = _perturbed()
    q = _poses()
    ours = m.motor_angles_deg(q)
    theirs = np.array([arm_poses.motor_angles(m.to_dict(), row) for row in q])
    assert np.abs(ours - theirs).max() < 1e-10


def test_inverse_undoes_forward_joint_by_joint():
    m = _perturbed(2)
    q = _poses(200, 3, lim=89.0)
    assert np.abs(m.joint_angles_deg(m.motor_angles_deg(q)) - q).max() < 1e-9
    with pytest.raises(ValueError, match="beyond"):
        m.joint_angles_deg([[0, 0, 0, 0, 0, 1e4]])


def test_jacobians_match_finite_differences():
    m = _perturbed(4)
    p, q = m.vector, _poses(20, 5)
    eps = 1e-6
    num = np.stack([(motor_angles_deg(q, p + eps * e) - motor_angles_deg(q, p - eps * e)) / (2 * eps) for e in np.eye(19)], axis=-1)
    assert np.abs(parameter_jacobian(q, p) - num).max() < 1e-6
    numq = np.stack([(motor_angles_deg(q + 1e-5 * e, p) - motor_angles_deg(q - 1e-5 * e, p)) / 2e-5 for e in np.eye(6)], axis=-1)
    assert np.abs(joint_jacobian(q, p) - numq).max() < 1e-6


def test_swarm_evaluation_matches_one_by_one():
    P = np.stack([_perturbed(s).vector for s in range(4)])
    q = _poses(10, 6)
    batch = motor_angles_deg(q, P)
    assert batch.shape == (4, 10, 6)
    for k in range(4):
        assert np.allclose(batch[k], motor_angles_deg(q, P[k]), atol=1e-12)


def test_coupling_table_is_seed_table_1():
    t = coupling_table()
    for j in range(6):
        for i in range(6):
            want = "self" if i == j else ("coupled" if 1 <= i < j else "none")
            assert t[j, i] == want, (j, i)


def test_rank_17_and_the_two_scalings():
    m = _perturbed(7)
    rank, sv, null = jacobian_rank(protocol_joint_angles_deg(), m.vector)
    assert rank == 17 and sv[16] > 1e-6 * sv[0] and sv[17] < 1e-12 * sv[0]
    q = _poses(30, 8)
    for members, _ in ratio_groups():
        scaled = m.to_dict()
        for n in members:
            scaled[n] *= 1.07
        assert np.abs(WireModel.from_dict(scaled).motor_angles_deg(q) - m.motor_angles_deg(q)).max() < 1e-10
        v = np.array([1.0 if n in members else 0.0 for n in PARAMETER_NAMES])  # relative coordinates
        assert np.linalg.norm(null @ (null.T @ v) - v) < 1e-8  # the scaling lies in the numerical null space


def test_model_from_dict_names_what_is_wrong():
    d = dict(TABLE5_NOMINAL_MM)
    d.pop("h56")
    with pytest.raises(InputError, match="missing"):
        WireModel.from_dict(d)
    with pytest.raises(InputError, match="positive"):
        WireModel.from_dict({**TABLE5_NOMINAL_MM, "R": -3.0})
