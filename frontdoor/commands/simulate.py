"""``jawgauge simulate OUT``: a synthetic recording with known truth."""

from __future__ import annotations

import time

from ..control.profiles import PROFILES


def register(sub):
    p = sub.add_parser(
        "simulate",
        help="simulate the seed instrument and a synthetic camera into a recording folder",
        description=(
            "Simulate the cable-pulley instrument (1 kHz drive clock) and a synthetic camera looking at its jaw. "
            "Without --effect the seed-realistic backlash instrument is simulated; with --effect the clean instrument "
            "plus exactly the named effects (the vocabulary of docs/diagnosis.md; 'none' for a clean instrument)."
        ),
    )
    p.add_argument("out", help="output recording folder (must not exist)")
    p.add_argument("--instrument", choices=("jaw", "arm6"), default="jaw",
                   help="jaw: the cable-pulley jaw (seed 000, default); arm6: seed 001's six-joint arm rig, one top-view frame per "
                        "static pose (protocol sweeps + random validation poses), --effect dead_band=DEG / elasticity=DEG")
    p.add_argument("--validation-poses", type=int, default=50, metavar="N", help="arm6: random multi-joint poses after the protocol (default 50)")
    p.add_argument("--error-mm", type=float, default=0.1, metavar="MM", help="arm6: manufacturing errors uniform in +-MM on all 19 parameters (default 0.1)")
    p.add_argument("--step-deg", type=float, default=5.0, metavar="DEG", help="arm6: step of the protocol sweeps over -40..40 deg (default 5)")
    p.add_argument("--profile", default="sine", choices=PROFILES, help="motion profile of the expected angle θe (seed Fig. 12)")
    p.add_argument("--duration", type=float, default=20.0, metavar="S", help="duration in seconds (default 20)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="random seed (default 0)")
    p.add_argument("--effect", action="append", default=None, metavar="NAME=VALUE", help="switch an effect on, e.g. backlash=2.5, time_delay=0.02; repeat to combine")
    p.add_argument("--play-drift", action="append", default=None, metavar="FIELD=VALUE",
                   help="a play that drifts during the run, e.g. clearance_growth_per_s=0.015 (+30 %% over 20 s), clearance_swing=0.25 "
                        "with clearance_swing_hz=0.05, clearance_load_per_Nm=6; repeat to combine (docs/evaluation.md)")
    p.add_argument("--camera-fps", type=float, default=20.0, metavar="F", help="camera frame rate (default 20, the seed camera's)")
    p.add_argument("--no-video", action="store_true", help="write no frames; jaw.csv then holds an ideal external angle sensor's reading")
    p.add_argument("--video-format", default="png", choices=("png", "mkv", "mp4"), help="frames as a lossless PNG folder (default), lossless FFV1 .mkv, or lossy mp4v .mp4")
    p.add_argument("--image-size", default=None, metavar="WxH", help="camera image size (default 640x480; arm6 1600x1200)")
    p.add_argument("--clock-offset", type=float, default=0.0123, metavar="S", help="camera clock offset against the drive clock, seconds")
    p.add_argument("--clock-drift", type=float, default=35.0, metavar="PPM", help="camera clock drift, ppm")
    p.add_argument("--clock-jitter", type=float, default=50e-6, metavar="S", help="timestamp jitter (1-sigma), seconds")
    p.add_argument("--drop-rate", type=float, default=0.01, metavar="P", help="probability that a frame is dropped")
    p.add_argument("--trigger", action="store_true", help="log camera trigger edges in drive.csv (hardware-triggered camera)")
    p.add_argument("--drive-torque", action="store_true",
                   help="log the drive's torque on the drum in drive.csv (spindle_torque_Nm, 1 mN*m sensor noise), as a bench with a "
                        "torque sensor does: `sync --cable-compliance` takes the transmission lag from it; `train` then classifies "
                        "from the torque, which `compensate` does not take")
    p.add_argument("--rrd", metavar="FILE", help="also write a Rerun recording of the run (drive, truth, stages, frames)")
    p.add_argument("--like", metavar="RECORDING", help="replay this recording's motor angle through the plant (the profile, duration and "
                   "camera options are then not used); prints the angle gap to its measured jaw before and after")
    p.add_argument("--model", metavar="DIAGNOSIS", help="with --like: a diagnosis.json whose effects go on the plant "
                   "(without it: the nominal simulator, the clean instrument)")
    p.set_defaults(func=run)


def run(args) -> int:
    # the simulator, scipy and rerun are imported here, when used: `jawgauge --help` stays quick (issue #24)
    from ..pipeline.simulate import SimulationSpec, simulate_recording, true_clock
    from ..rerun_log import log_recording_rrd

    if args.like is not None or args.model is not None:
        return _run_like(args)
    if args.instrument == "arm6":
        return _run_arm(args)
    w, _, h = (args.image_size or "640x480").lower().partition("x")
    spec = SimulationSpec(
        profile=args.profile,
        duration_s=args.duration,
        seed=args.seed,
        effects=None if args.effect is None else tuple(args.effect),
        camera_fps=args.camera_fps,
        video=not args.no_video,
        video_format=args.video_format,
        image_size=(int(w), int(h)),
        clock_offset_s=args.clock_offset,
        clock_drift_ppm=args.clock_drift,
        clock_jitter_s=args.clock_jitter,
        drop_probability=args.drop_rate,
        trigger=args.trigger,
        drive_torque=args.drive_torque,
        play_drift=tuple(_drift_pairs(args.play_drift or ())),
    )
    t0 = time.perf_counter()
    rec, timing = simulate_recording(args.out, spec)
    if args.rrd:
        # the frames on the drive clock ('time') with the simulator's true camera clock, beside the drive streams
        clock = true_clock(rec) if rec.frames is not None else None
        log_recording_rrd(args.rrd, rec, name=f"simulate {rec.path.name}", clock=clock, clock_from="the simulator's true camera clock")
    s = rec.summary()["streams"]
    frames = f", {s['frames']['samples']} frames @ {args.camera_fps:g} fps" if "frames" in s else ""
    effects = rec.meta["effects"]
    if args.effect is None:
        clearance = rec.meta["true_parameters"]["plant"]["clearance_deg"]
        instrument = f"seed instrument (clearance {clearance:g} deg)"
    else:
        instrument = "clean instrument + " + (", ".join(effects) or "no effect")
    if spec.play_drift:
        instrument += ", the play drifting (" + ", ".join(f"{k}={v:g}" for k, v in spec.play_drift) + ")"
    print(
        f"simulate: {rec.path}: {args.profile} {args.duration:g} s, {s['drive']['samples']} drive samples{frames}; "
        f"{instrument}; {time.perf_counter() - t0:.1f} s"
    )
    return 0


def _run_arm(args) -> int:
    from ..pipeline.arm import ArmRigSpec, ArmView, simulate_arm

    view = ArmView()
    if args.image_size:
        w, _, h = args.image_size.lower().partition("x")
        view = view.scaled((int(w), int(h)))
    effects = tuple(e for e in (args.effect or ()) if e != "none")
    spec = ArmRigSpec(seed=args.seed, error_mm=args.error_mm, effects=effects, step_deg=args.step_deg,
                      validation_poses=args.validation_poses, video=not args.no_video, view=view)
    t0 = time.perf_counter()
    rig = simulate_arm(args.out, spec)
    fx = ", ".join(f"{n}={v:g}" for n, v in spec.effects) or "no hidden effect"
    frames = "no frames" if args.no_video else f"{len(rig.frame)} frames {view.image_size[0]}x{view.image_size[1]}"
    print(f"simulate: {rig.path}: arm6, {int((~rig.heldout).sum())} protocol + {int(rig.heldout.sum())} validation poses, {frames}; "
          f"manufacturing errors +-{args.error_mm:g} mm; {fx}; {time.perf_counter() - t0:.1f} s")
    return 0


def _run_like(args) -> int:
    from ..io import InputError
    from ..pipeline.simulate import simulate_like
    from .diagnose import start_model
    from ..rerun_log import log_recording_rrd

    if args.like is None:
        raise InputError(None, "--model needs --like RECORDING (the run to re-simulate)", "add --like RECORDING")
    # a session's model (diagnose REC1 REC2 ...) takes its parameters at the replayed run's conditions
    model = start_model(args.model, args.like) if args.model else None
    t0 = time.perf_counter()
    rec, replay = simulate_like(args.out, args.like, model, model_source=args.model, seed=args.seed)
    if args.rrd:
        log_recording_rrd(args.rrd, rec, name=f"simulate {rec.path.name}")
    fx = ", ".join(replay["effects"]) or "no effect (the nominal simulator)"
    gap = ""
    if "gap_before" in replay:
        gap = (f"; held-out angle gap to the measured jaw {replay['gap_before']['angle_rms_deg']:.4g} deg (nominal) -> "
               f"{replay['gap_after']['angle_rms_deg']:.4g} deg ({100 * (replay['shrink'] or 0):.0f} % shrink)")
    print(f"simulate: {rec.path}: replayed {args.like} through the clean instrument + {fx}{gap}; {time.perf_counter() - t0:.1f} s")
    for note in replay["notes"]:
        print(f"  note: {note}")
    return 0


def _drift_pairs(items):
    """``FIELD=VALUE`` strings of ``--play-drift`` as ``(field, value)`` pairs."""
    from ..control.effects import parse_name_value
    from ..control.plant import DRIFT_FIELDS

    for item in items:
        yield parse_name_value(item, dict.fromkeys(DRIFT_FIELDS, "number"), what="--play-drift field")
