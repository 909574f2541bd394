"""Seed 001's identification, replicated and extended: PSO (Table 4) beside Levenberg–Marquardt.

Figures printed:

1. Table 5's simulation experiment: 0.1 mm on all 19 parameters, 100 random
   joint sets, noise-free. PSO's fitness (seed: 0.074) and its 19 "identified
   errors" (raw, and moved onto the gauge D, R = nominal) beside LM's, against
   the identifiable truth (the gauge's image of the introduced errors);
   rank and singular values.
2. The same with vision-level noise on the joint angles (ours: 0.02°, the
   seed's AVM level: 0.5°) and 0.01° encoders: each method's errors on the
   identifiable combinations (in σ), what the swarm reports along the two
   unidentifiable directions over seeds, wall time and evaluations, and the
   motor RMS on 200 unseen poses: nominal, identified, and the floor (the true
   model from the same noisy joint angles).
3. Repeatability (ISO 9283) of the simulated arm's end effector on 4 targets ×
   5 repetitions (seed Fig. 13), commanded with the nominal and the identified
   model: RP and AP.
4. The diagnosis on an arm with a hidden dead band: the effect named, the gap
   before and after on unseen poses; and on a clean arm (no false alarm).

Run: ``python benchmarks/bench_identify.py [--quick]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from jawgauge.calibration.arm_discrepancy import diagnose_arm
from jawgauge.calibration.identify import WireIdentifier, identifiability
from jawgauge.calibration.repeatability import repeatability
from jawgauge.control.arm import ArmConfig, planar_positions_mm, simulate_poses
from jawgauge.control.wire import PARAMETER_NAMES, WireModel, protocol_joint_angles_deg
from jawgauge.poses import PosesTable

NOM = WireModel.nominal()
TRUE = WireModel(tuple(NOM.vector + 0.1))


def _rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def table5(seed):
    q = np.random.default_rng(seed).uniform(-40, 40, (100, 6))
    m = TRUE.motor_angles_deg(q)
    ident = identifiability(q, NOM.vector)
    print("\n== 1. Table 5's experiment (0.1 mm on all 19, 100 random joint sets, noise-free) ==")
    print(f"rank {ident.rank} of 19; smallest singular values (relative): {', '.join(f'{v / ident.singular_values[0]:.1e}' for v in ident.singular_values[-4:])}")
    for w in ident.null_directions:
        print(f"  {w}")
    both = WireIdentifier(method="both", random_state=seed).fit(q, m)
    pso, lm = both.methods_["pso"], both.methods_["lm"]
    # the identifiable truth: the introduced model moved onto the gauge (D, R at nominal)
    t = TRUE.vector.copy()
    t[[0, 1]] *= NOM["D"] / TRUE["D"]
    t[2:] *= NOM["R"] / TRUE["R"]
    raw = np.array(list(pso["raw_mm"].values())) - NOM.vector
    gp = np.array(list(pso["identified_mm"].values())) - NOM.vector
    gl = both.params_ - NOM.vector
    print(f"PSO fitness {pso['fitness_deg']:.4f} deg (seed: 0.074), {pso['evaluations']} evaluations, {pso['seconds']:.2f} s; "
          f"LM from PSO's best: fitness {lm['fitness_deg']:.1e} deg, {lm['evaluations']} evaluations, {lm['seconds'] * 1e3:.1f} ms")
    print(f"{'param':>6} {'introduced':>10} {'seed PSO':>9} {'our PSO raw':>11} {'PSO gauge':>9} {'LM gauge':>9} {'identifiable truth':>18}")
    seed_t5 = [0.0903, 0.0938, 0.0749, 0.0814, 0.0952, 0.0826, 0.088, 0.0855, 0.0863, 0.0949, 0.089, 0.0853, 0.0848, 0.0846, 0.0897, 0.0856, 0.0914, 0.0803, 0.078]
    for k, n in enumerate(PARAMETER_NAMES):
        print(f"{n:>6} {0.1:>10.4f} {seed_t5[k]:>9.4f} {raw[k]:>11.4f} {gp[k]:>9.4f} {gl[k]:>9.4f} {t[k] - NOM.vector[k]:>18.4f}")
    print(f"max |LM - identifiable truth| = {np.abs(both.params_ - t).max():.1e} mm; PSO (gauge) {np.abs(gp + NOM.vector - t).max():.4f} mm")


def noisy(noise_deg, seeds, n_unseen):
    rng = np.random.default_rng(100)
    q_fit = protocol_joint_angles_deg()
    q_un = rng.uniform(-40, 40, (n_unseen, 6))
    rows = {"pso": [], "lm": [], "both": []}
    floors, nominal = [], []
    raw_dD, raw_R = [], []
    for s in seeds:
        g = np.random.default_rng(s)
        enc = 0.01
        m_fit = np.round(TRUE.motor_angles_deg(q_fit) / enc) * enc
        m_un = np.round(TRUE.motor_angles_deg(q_un) / enc) * enc
        qf = q_fit + g.normal(0, noise_deg, q_fit.shape)
        qu = q_un + g.normal(0, noise_deg, q_un.shape)
        floors.append(_rms(TRUE.motor_angles_deg(qu) - m_un))
        nominal.append(_rms(NOM.motor_angles_deg(qu) - m_un))
        for method in rows:
            t0 = time.perf_counter()
            est = WireIdentifier(method=method, random_state=s).fit(qf, m_fit)
            secs = time.perf_counter() - t0
            combos = est.combinations()
            z = [abs(c["identified"] - TRUE[c["expression"].split("/")[0]] / TRUE[c["expression"].split("/")[1]]) / c["sigma"] for c in combos]
            evals = sum(v["evaluations"] for v in est.methods_.values())
            rows[method].append((_rms(est.predict(qu) - m_un), max(z), secs, evals, est.methods_.get("pso", est.methods_.get("lm"))["fitness_deg"]))
            if method == "pso":
                r = est.methods_["pso"]["raw_mm"]
                raw_dD.append(r["D"])
                raw_R.append(r["R"])
    print(f"\n-- joint noise {noise_deg} deg, encoders 0.01 deg, seed protocol (102 poses) fitted, {n_unseen} unseen random poses, {len(seeds)} seeds --")
    print(f"unseen motor RMS: nominal {np.mean(nominal):.4f} deg; floor (true model, same noisy joints) {np.mean(floors):.4f} deg")
    for method, vals in rows.items():
        v = np.array(vals)
        print(f"  {method:>4}: unseen RMS {v[:, 0].mean():.4f} deg ({v[:, 0].mean() / np.mean(floors):.2f}x floor), fitness {v[:, 4].mean():.4f} deg, "
              f"worst identifiable-combination error {v[:, 1].max():.1f} sigma, {v[:, 2].mean():.2f} s, {v[:, 3].mean():.0f} evaluations")
    print(f"  the swarm along the unidentifiable directions over seeds: D = {np.min(raw_dD):.3f}…{np.max(raw_dD):.3f} mm, "
          f"R = {np.min(raw_R):.3f}…{np.max(raw_R):.3f} mm (arbitrary; LM holds them at the gauge)")


def fig13(seed):
    """4 targets, 5 repetitions, P1→P2→P3→P4, commanded with the nominal and the identified model."""
    arm = ArmConfig.seeded(seed, effects=(("dead_band", 0.1),))
    g = np.random.default_rng(seed)
    q_fit, m_fit, _ = simulate_poses(protocol_joint_angles_deg(), arm, g)
    est = WireIdentifier(method="lm").fit(q_fit + g.normal(0, 0.02, q_fit.shape), m_fit)
    ident = WireModel(tuple(est.params_))
    targets = np.array([[0, 30, -20, 20, 10, -10], [0, -30, 20, -20, -10, 10], [25, 10, 10, 10, 10, 10], [-25, -10, -10, -10, -10, -10]], float)
    seq = np.tile(targets, (5, 1))
    print("\n== 3. Repeatability (ISO 9283) of the end effector, 4 targets x 5 repetitions (seed Fig. 13), seed Table 2 link lengths ==")
    print(f"{'target':>6} {'RP nominal':>11} {'RP identified':>14} {'AP nominal':>11} {'AP identified':>14}   (mm)")
    out = {}
    for name, model in (("nominal", NOM), ("identified", ident)):
        q, _, _ = simulate_poses(seq, arm, np.random.default_rng(seed + 1), model=model)
        pos = planar_positions_mm(q, arm.link_lengths_mm)[:, -1] * 1e-3
        want = planar_positions_mm(targets, arm.link_lengths_mm)[:, -1] * 1e-3
        out[name] = [repeatability(pos[k::4], commanded_m=want[k]) for k in range(4)]
    for k in range(4):
        a, b = out["nominal"][k], out["identified"][k]
        print(f"{'P' + str(k + 1):>6} {a['rp_m'] * 1e3:>11.4f} {b['rp_m'] * 1e3:>14.4f} {a['ap_m'] * 1e3:>11.3f} {b['ap_m'] * 1e3:>14.3f}")
    print("  (seed, real arm: RP 9.62/3.03/3.93/1.32 mm before, 4.53/2.14/2.45/0.91 mm after. In simulation identification moves the "
          "barycentre (AP) and leaves the scatter (RP: servo error and dead band) as it was.)")


def diagnosis(seed):
    print("\n== 4. The diagnosis on the arm (camera noise 0.02 deg, 40 unseen random poses) ==")
    for effects in ((("dead_band", 0.4),), (("dead_band", 0.1),), (), (("elasticity", 0.3),)):
        arm = ArmConfig.seeded(seed, effects=effects)
        g = np.random.default_rng(seed)
        targets = np.vstack([protocol_joint_angles_deg(), g.uniform(-40, 40, (40, 6))])
        q, m, _ = simulate_poses(targets, arm, g)
        t = PosesTable(q + g.normal(0, 0.02, q.shape), m, heldout=np.r_[np.zeros(102, bool), np.ones(40, bool)])
        d = diagnose_arm(t)
        b, a = d["baseline_gap"], d["final_gap"]
        named = d["found"][0]["params"] if d["found"] else {}
        print(f"  hidden {', '.join(f'{n}={v}' for n, v in effects) or 'nothing':<16} -> verdict {d['verdict']:<10} "
              f"unseen gap {b['heldout_motor_rms_deg']:.4f} -> {a['heldout_motor_rms_deg']:.4f} deg, CV gap {b['motor_rms_deg']:.4f} -> "
              f"{a['motor_rms_deg']:.4f} deg {('widths ' + ', '.join(f'{w:.3f}' for w in named['width_deg'])) if 'width_deg' in named else ''}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds and unseen poses")
    args = ap.parse_args(argv)
    seeds = range(3) if args.quick else range(10)
    n_unseen = 50 if args.quick else 200
    table5(0)
    print("\n== 2. With vision-level noise ==")
    for noise in (0.02, 0.5):
        noisy(noise, seeds, n_unseen)
    fig13(3)
    diagnosis(4)


if __name__ == "__main__":
    main()
