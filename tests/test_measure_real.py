"""Vision on real footage: the servo-webcam photos (not made by this project).

A green tapered pointer on a hobby servo, 181 webcam JPEGs commanded to 0..180 deg
(``../shared/data/servo-webcam/``; the tests skip when the folder is absent). The
only reference is the command: a hobby servo holds it to about +-1 deg, so against
the command (only the zero offset and the sense fitted) a correct measurement of
the jaw shows the servo's own error (the data README's mask + fitLine reference of
the pointer's axis: 1.24 deg RMS, 3.96 deg max) plus what one side of a tapered
pointer seen at a slant adds (up to ~2 deg against its axis, and JPEG about 1 deg more
at the worst frame): RMS up to 2 deg, a
worst frame up to 7 deg. A tool that takes a static edge or the wrong side of the
pointer is off by tens of degrees, or by the taper (~15 deg).
"""

from pathlib import Path

import cv2
import numpy as np
import pytest

from jawgauge.vision.measure import MeasureConfig, measure_frames

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
SERVO = DATA / "servo-webcam"

pytestmark = pytest.mark.skipif(not SERVO.is_dir(), reason=f"real servo photos not present at {SERVO}")


def _photos(step):
    cmd = np.arange(0, 181, step)
    return cmd.astype(float), [cv2.imread(str(SERVO / f"{n}_degree.jpg")) for n in cmd]


def _against_command(r, cmd):
    """``(ok share, rms, max, sense)``: theta = s * command + c, only s = +-1 and c fitted."""
    ok = r.ok & np.isfinite(r.theta_deg)
    best = None
    for s in (1.0, -1.0):
        e = r.theta_deg[ok] - s * cmd[ok]
        e = e - e.mean()
        cand = (float(np.sqrt(np.mean(e**2))), float(np.max(np.abs(e))), s)
        best = cand if best is None or cand[0] < best[0] else best
    return float(ok.mean()), *best


def _measure(images):
    return measure_frames([(k, k / 25.0, im) for k, im in enumerate(images)], MeasureConfig(), show_progress=False)


def test_servo_photos_in_order_follow_the_command_with_no_options():
    cmd, images = _photos(2)
    r = _measure(images)
    share, rms, worst, sense = _against_command(r, cmd)
    assert share >= 0.95, (share, r.summary())
    assert sense == 1.0  # the pointer turns counter-clockwise on screen as the command grows
    assert rms <= 2.0 and worst <= 7.0, (rms, worst, r.note)
    # the jaw's hinge: the servo's output shaft, near (366, 239) px in these photos
    assert r.pivot_px is not None and np.hypot(r.pivot_px[0] - 366.0, r.pivot_px[1] - 239.0) < 10.0
    assert "colour channel" in r.note  # the green pointer is measured in colour, not grey


@pytest.mark.parametrize("variant", ["mirror", "rotate90", "reversed"])
def test_servo_photos_rotated_mirrored_or_reversed(variant):
    cmd, images = _photos(3)
    if variant == "mirror":  # clockwise motion on screen
        images = [cv2.flip(im, 1) for im in images]
    elif variant == "rotate90":  # portrait
        images = [cv2.rotate(im, cv2.ROTATE_90_COUNTERCLOCKWISE) for im in images]
    else:
        cmd, images = cmd[::-1], images[::-1]
    r = _measure(images)
    share, rms, worst, sense = _against_command(r, cmd)
    assert share >= 0.95, (variant, share, r.summary())
    assert sense == (-1.0 if variant == "mirror" else 1.0)
    assert rms <= 2.0 and worst <= 7.0, (variant, rms, worst)


def _jpeg(im, quality):
    return cv2.imdecode(cv2.imencode(".jpg", im, [cv2.IMWRITE_JPEG_QUALITY, quality])[1], cv2.IMREAD_COLOR)


@pytest.mark.parametrize("variant", ["text order", "jpeg q50", "crop"])
def test_servo_photos_reordered_recompressed_or_cropped(variant):
    # the failure classes of the previous round: a folder read as text (0, 1, 10, 100, ...:
    # the jaw jumps between frames and tracking lands on whatever lies where it was),
    # a second JPEG pass (the noise's filter broke the jaw's edge, the pivot was a
    # coincidence of scene lines) and a crop (the filter chosen on three frames)
    cmd, images = _photos(3)
    if variant == "text order":
        order = sorted(range(len(cmd)), key=lambda i: str(int(cmd[i])))
        cmd, images = cmd[order], [images[i] for i in order]
    elif variant == "jpeg q50":
        images = [_jpeg(im, 50) for im in images]
    else:
        images = [im[40:340, 160:580].copy() for im in images]
    r = _measure(images)
    share, rms, worst, sense = _against_command(r, cmd)
    assert share >= 0.95, (variant, share, r.summary())
    assert sense == 1.0
    assert rms <= 2.0 and worst <= 7.0, (variant, rms, worst, r.note)


def test_tracking_does_not_trade_the_jaw_for_a_static_edge_it_jumped_onto():
    # every other photo read as text (0, 10, 100, 102, ..., 16, 160, ...): from 16 deg the jaw
    # jumps to 160 deg and lies along the servo's top edge, which keeps the sequence's loose
    # distance from the pivot and turns within the tracker's gate; its distance from the
    # pivot jumps from the last frame's (38 px against 28), so it is not the jaw's side
    cmd, images = _photos(2)
    order = sorted(range(len(cmd)), key=lambda i: str(int(cmd[i])))
    cmd, images = cmd[order], [images[i] for i in order]
    r = _measure(images)
    share, rms, worst, sense = _against_command(r, cmd)
    assert share >= 0.95 and sense == 1.0, (share, r.summary())
    assert rms <= 2.0 and worst <= 7.0, (rms, worst, r.note)
