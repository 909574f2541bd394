"""``jawgauge identify POSES.csv --out DIR``: seed 001's wire model from a poses table.

Writes ``DIR/identification.json`` (format ``jawgauge-identification/1``),
``DIR/diagnosis.json`` (what the identified model still misses, if anything),
``DIR/residuals.csv`` and ``DIR/identification.rrd``.
"""

from __future__ import annotations


def register(sub):
    p = sub.add_parser(
        "identify",
        help="identify the arm's wire model (seed 001) from a poses table: PSO and/or Levenberg-Marquardt, rank, sigma",
        description=(
            "Identify the 19 parameters of seed 001's closed-loop wire model from joint angles (vision) and motor angles "
            "(encoders). Reports the Jacobian's singular values and rank, the directions no data can identify (held at "
            "their nominal values: the gauge), 1-sigma of the rest from the residuals' noise, predictions on held-out "
            "poses, and names a joint effect the model misses."
        ),
    )
    p.add_argument("poses", help="poses table: joint1_deg..joint6_deg, motor1_deg..motor6_deg [, joint{i}_sigma_deg, heldout]")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--method", choices=("pso", "lm", "both"), default="both", help="PSO as seed Table 4, Levenberg-Marquardt from the nominal model, or PSO then LM from its best (default)")
    p.add_argument("--nominal", metavar="FILE.json", help="nominal model {NAME: mm} (default seed Table 5's theoretical values)")
    p.add_argument("--heldout", metavar="POSES.csv", help="a second poses table, never fitted, to test the predictions on")
    p.add_argument("--seed", type=int, default=0, help="the swarm's random seed (default 0)")
    p.add_argument("--no-diagnose", action="store_true", help="do not look for a joint effect the model misses")
    p.add_argument("--rrd", metavar="FILE", help="Rerun recording (default OUT/identification.rrd)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..pipeline.identify import run_identification

    done = run_identification(args.poses, args.out, method=args.method, nominal=args.nominal, seed=args.seed,
                              heldout=args.heldout, rrd=args.rrd, diagnose=not args.no_diagnose)
    r = done.result
    fit = r["fit"]
    for w in r["warnings"]:
        print(f"identify: warning: {w}")
    for words in r["null_directions"]:
        print(f"  not identifiable: {words}")
    held = r["heldout"]
    held_txt = (f"; {held['n_poses']} held-out poses {held['motor_rms_deg_nominal']:.4f} -> {held['motor_rms_deg_identified']:.4f} deg"
                if held else "")
    diag = done.diagnosis
    diag_txt = ""
    if diag is not None:
        diag_txt = f"; missing effect: {diag['verdict']}"
        if diag["found"]:
            f0 = diag["found"][0]
            diag_txt += f" (gap {f0['gap_before']['motor_rms_deg']:.4f} -> {f0['gap_after']['motor_rms_deg']:.4f} deg)"
    print(f"identify: {args.poses}: {args.method}, rank {r['rank']} of {r['n_parameters']}, motor RMS "
          f"{fit['motor_rms_deg_before']:.4f} -> {fit['motor_rms_deg_after']:.4f} deg on {fit['n_poses']} poses{held_txt}{diag_txt}; "
          f"wrote {done.json_path}")
    return 0
