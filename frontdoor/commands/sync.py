"""``jawgauge sync RECORDING``: camera clock → drive clock; writes jaw.csv and sync.json."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported when used (scipy, sklearn): `jawgauge --help` stays quick (issue #24)
    from ..calibration.timesync import SyncConfig


def register(sub):
    p = sub.add_parser(
        "sync",
        help="estimate camera-to-drive clock offset and drift; write jaw.csv (drive clock) and sync.json",
        description=(
            "Align the measured jaw angle (camera clock) with the motor angle (drive clock) where the transmission "
            "moves normally, or use the camera trigger edges when drive.csv has a trigger column. Model: "
            "t_drive = t_cam*(1 + drift_ppm*1e-6) + offset_s. Adds jaw.csv and sync.json to the recording folder "
            "(or --out DIR); measures the frames first when there is no angles.csv."
        ),
    )
    p.add_argument("recording", help="recording folder (jawgauge-recording/1) with frames")
    p.add_argument("--angles", metavar="CSV", help="measured angles (jawgauge measure output); default RECORDING/angles.csv, else measure now")
    p.add_argument("--out", metavar="DIR", help="write jaw.csv and sync.json here instead of into the recording")
    p.add_argument("--force", action="store_true", help="replace an existing jaw.csv / sync.json")
    add_sync_options(p)
    p.add_argument("--cable-compliance", type=float, default=None, metavar="DEG_PER_NM",
                   help="angle method: take the transmission lag from drive.csv's torque (--lag-torque-column) and this cable "
                        "stretch per N*m (jaw-equivalent degrees; e.g. identify_compliance on a bench run with a jaw encoder)")
    p.add_argument("--cable-compliance-sigma", type=float, default=0.0, metavar="DEG_PER_NM", help="1-sigma of --cable-compliance")
    p.add_argument("--lag-torque-column", default="spindle_torque_Nm", choices=("spindle_torque_Nm", "load_torque_Nm"),
                   help="the drive.csv torque that stretches the cable (default spindle_torque_Nm)")
    p.add_argument("--lag-model-floor-s", type=float, default=0.015, metavar="S",
                   help="with --cable-compliance: the lag the stretch may leave unexplained (default 0.015, chosen on real "
                        "MRD runs; 0 for a pure cable)")
    p.add_argument("--rrd", metavar="FILE", help="also write a Rerun recording: drive streams, the synced jaw angle, truth if any, frames")
    p.set_defaults(func=run)


def add_sync_options(p) -> None:
    """The options of how to sync, shared with ``jawgauge batch sync`` (read back by :func:`sync_config`)."""
    p.add_argument("--method", default="auto", choices=("auto", "angle", "trigger"), help="auto: trigger edges when drive.csv has them, else angles")
    p.add_argument("--no-gain", action="store_true", help="do not fit a jaw/motor scale (assume 1)")
    p.add_argument("--trigger-reference", default="rise", choices=("rise", "centre"),
                   help="frame time = rising edge + exposure/2 (rise) or the pulse centre (centre)")
    p.add_argument("--lag-s", "--transmission-lag", dest="lag_s", type=float, default=None, metavar="S",
                   help="measured lag of the jaw behind the motor (e.g. apparent_transmission_lag_s of a triggered run of the "
                        "same rig); the angle method adds it to the offset. Without it the lag is bounded by the instrument class "
                        "(a cable mode of at least 5 Hz: up to 64 ms) and that bound goes into offset_sigma_s")
    p.add_argument("--lag-sigma-s", type=float, default=0.0, metavar="S", help="1-sigma of --lag-s (default 0)")
    p.add_argument("--lag-change-s", type=float, default=None, metavar="S",
                   help="how far the lag may change during a run; it fakes a drift and widens drift_sigma_ppm "
                        "(default 0.02 without --lag-s, 0 with it)")


def sync_config(args) -> SyncConfig:
    """The :class:`SyncConfig` of the options :func:`add_sync_options` added."""
    from ..calibration.timesync import SyncConfig

    return SyncConfig(method=args.method, fit_gain=not args.no_gain, trigger_reference=args.trigger_reference,
                      transmission_lag_s=args.lag_s, transmission_lag_sigma_s=args.lag_sigma_s,
                      lag_change_s=args.lag_change_s)


def run(args) -> int:
    from ..pipeline.sync import sync_recording, write_sync_rrd

    cfg = sync_config(args)
    torque_lag = None
    if args.cable_compliance is not None:
        from ..calibration.lag import Compliance, TorqueLagConfig

        torque_lag = TorqueLagConfig(Compliance(args.cable_compliance, args.cable_compliance_sigma), args.lag_torque_column,
                                     model_floor_s=args.lag_model_floor_s)
    run = sync_recording(args.recording, out_path=args.out, force=args.force, angles=args.angles, config=cfg,
                         torque_lag=torque_lag)
    res, doc = run
    warning = run.trust_warning()
    if args.rrd:
        write_sync_rrd(args.rrd, args.recording, res, out_path=args.out)
    for note in doc["notes"]:
        print(f"  note: {note}")
    print(
        f"sync: {args.recording}: {res.method}, offset {res.offset_s * 1e3:.4f} ± {res.offset_sigma_s * 1e3:.4f} ms, "
        f"drift {res.drift_ppm:.2f} ± {res.drift_sigma_ppm:.2f} ppm, {res.n_used}/{res.n_frames} frames used, "
        f"residual {res.residual_rms_deg:.4f} deg; wrote jaw.csv ({doc['jaw_rows']} rows) and sync.json"
        + (f". {warning}" if warning else "")
    )
    return 0
