"""Vision on real footage: the servo-webcam photos, with no options, against the command.

    python benchmarks/bench_vision_real.py [--quick] [--no-cli] [--data DIR] [--docs-image]

The photos (``../shared/data/servo-webcam/``: 181 real 640x480 webcam JPEGs of a
green tapered pointer on a hobby servo, ``N_degree.jpg`` commanded to N deg) are
measured by ``measure_frames`` with the default ``MeasureConfig()`` and, beside
it, by a plain colour mask + ``cv2.fitLine`` (the reference the data README
cites: an HSV green mask, the largest blob, ``cv2.fitLine`` over its outline =
both sides). Error against the command: per run only the zero offset and the
sign (CCW/CW on screen) are fitted, ``theta = s * commanded + c`` with
``s = +-1`` and ``c`` the mean (least squares); RMS and max of what is left.

Printed: the servo table (ours beside the reference; the folder as given through
the CLI ``jawgauge measure DIR --out CSV``, the user's path, when not --no-cli),
then the variants this script makes of the photos (rotations, a non-right
rotation, reversed and shuffled order, steps of 3 and 6 deg, rescale, mirror =
clockwise motion, crop, portrait, JPEG recompression), each with its ok share,
RMS, max and frames/s, and the spread over them. Writes a plot of the error
against the commanded angle to benchmarks/out/vision_real_error.png.

Which part chose the rules: the colour channel and the tolerances were chosen on
the independent renderer and on the photos in commanded order. The variants were
only reported on in the round that made them; the next round's acquisition rules
(the jaw's filter, scene edges in any order, wider filters when few frames back the
pivot) were made after looking at three failing ones (text order, JPEG q50, crop),
so those three are no longer held out.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from jawgauge.vision.measure import MeasureConfig, measure_frames  # noqa: E402

cv2.setNumThreads(1)
ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data" / "servo-webcam"
OUT = ROOT / "benchmarks" / "out"


def load(folder: Path):
    """The photos in commanded order: ``(commanded_deg, BGR image)``."""
    items = sorted((int(p.name.split("_")[0]), p) for p in folder.glob("*_degree.jpg"))
    return np.array([n for n, _ in items], float), [cv2.imread(str(p)) for _, p in items]


def reference_angle(img) -> float:
    """Mask + fitLine: the green blob's outline (both sides) fitted by cv2.fitLine, pointing to the tip."""
    mask = cv2.inRange(cv2.cvtColor(img, cv2.COLOR_BGR2HSV), (35, 80, 40), (90, 255, 255))
    cs, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not cs:
        return float("nan")
    c = max(cs, key=cv2.contourArea).reshape(-1, 2).astype(np.float32)
    vx, vy, _, _ = cv2.fitLine(c, cv2.DIST_L2, 0, 0.01, 0.01).ravel()
    cen = c.mean(0)
    far = c[np.argmax(((c - cen) ** 2).sum(1))]
    if (far - cen) @ np.array([vx, vy]) < 0:
        vx, vy = -vx, -vy
    return float(np.degrees(np.arctan2(-vy, vx)))


def score(theta_deg, ok, commanded):
    """``(ok share, rms, max, sign, errors)``: ``theta = s * commanded + c`` with only ``s = +-1``
    and the offset ``c`` fitted (mean over the ok frames)."""
    ok = np.asarray(ok, bool) & np.isfinite(theta_deg)
    best = (np.nan, np.nan, 0, np.full(len(commanded), np.nan))
    if ok.sum() < 2:
        return float(ok.mean()), *best
    for s in (1, -1):
        e = np.full(len(commanded), np.nan)
        d = theta_deg[ok] - s * commanded[ok]
        e[ok] = d - d.mean()
        rms = float(np.sqrt(np.nanmean(e**2)))
        if not np.isfinite(best[0]) or rms < best[0]:
            best = (rms, float(np.nanmax(np.abs(e))), s, e)
    return float(ok.mean()), *best


def ours(images, commanded, config=MeasureConfig()):
    frames = [(i, i / 25.0, im) for i, im in enumerate(images)]
    r = measure_frames(frames, config, show_progress=False)
    return r, score(r.theta_deg, r.ok, commanded)


def reference(images, commanded):
    a = np.array([reference_angle(im) for im in images])
    ok = np.isfinite(a)
    th = np.full(len(a), np.nan)
    th[ok] = np.unwrap(a[ok], period=360.0)
    return score(th, ok, commanded)


def rotate(img, deg):
    h, w = img.shape[:2]
    m = cv2.getRotationMatrix2D((w / 2, h / 2), deg, 1.0)
    return cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def jpeg(img, q):
    return cv2.imdecode(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, q])[1], cv2.IMREAD_COLOR)


def variants(commanded, images, quick: bool, seed: int = 0):
    """``(name, commanded, images)`` for each variant made from the photos (made here, in memory)."""
    rng = np.random.default_rng(seed)
    idx = np.arange(len(images))
    sub = idx[::2] if quick else idx
    pick = lambda ii, f=lambda im: im: (commanded[ii], [f(images[i]) for i in ii])  # noqa: E731
    out = [
        ("rotated 90", *pick(sub, lambda im: cv2.rotate(im, cv2.ROTATE_90_COUNTERCLOCKWISE))),
        ("rotated 180", *pick(sub, lambda im: cv2.rotate(im, cv2.ROTATE_180))),
        ("rotated 270", *pick(sub, lambda im: cv2.rotate(im, cv2.ROTATE_90_CLOCKWISE))),
        ("rotated 33", *pick(sub, lambda im: rotate(im, 33.0))),
        ("reversed order", *pick(idx[::-1][:: 2 if quick else 1])),
        ("shuffled order", *pick(rng.permutation(sub))),
        ("text order (0,1,10,100..)", *pick(np.array(sorted(sub, key=lambda i: str(int(commanded[i]))))) ),
        ("step 3 deg", *pick(idx[::3])),
        ("step 6 deg", *pick(idx[::6])),
        ("scale 0.5", *pick(sub, lambda im: cv2.resize(im, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA))),
        ("scale 1.5", *pick(sub, lambda im: cv2.resize(im, None, fx=1.5, fy=1.5, interpolation=cv2.INTER_CUBIC))),
        ("mirror (CW motion)", *pick(sub, lambda im: cv2.flip(im, 1))),
        ("crop 420x300", *pick(sub, lambda im: im[40:340, 160:580].copy())),
        ("portrait 300x480", *pick(sub, lambda im: im[:, 220:520].copy())),
        ("JPEG q75", *pick(sub, lambda im: jpeg(im, 75))),
        ("JPEG q50", *pick(sub, lambda im: jpeg(im, 50))),
    ]
    return out


def cli(folder: Path):
    """``jawgauge measure FOLDER --out CSV`` as a user runs it: ``(theta, ok, commanded, seconds, stdout)``,
    the rows matched to the photos by the ``source`` column when the CSV has one, else by the
    order the frame reader lists the folder in."""
    from jawgauge.frames import open_source

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "servo.csv"
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "jawgauge", "measure", str(folder), "--out", str(out)],
                              capture_output=True, text=True, cwd=ROOT)
        secs = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"jawgauge measure failed:\n{proc.stderr}")
        with open(out) as f:
            rows = list(csv.DictReader(f))
    if rows and "source" in rows[0]:
        names = [Path(r["source"]).name for r in rows]
    else:
        src = open_source(folder)
        names = [Path(p).name for p in getattr(src, "paths", [])] or sorted(p.name for p in folder.glob("*.jpg"))
    commanded = np.array([int(n.split("_")[0]) for n in names], float)
    theta = np.array([float(r["theta_deg"]) if r["theta_deg"] else np.nan for r in rows])
    ok = np.array([r["ok"] == "1" for r in rows])
    return theta, ok, commanded, secs, (proc.stdout + proc.stderr).strip()


def fmt(name, s, fps=None, extra=""):
    share, rms, mx, sign = s[0], s[1], s[2], s[3]
    sense = {1: "CCW", -1: "CW"}.get(sign, "-")
    f = f"{fps:7.1f}" if fps is not None else "      -"
    return f"{name:28s} {100 * share:6.1f} % {rms:7.2f} {mx:7.2f}  {sense:>3s} {f} {extra}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="every other photo in the variants")
    ap.add_argument("--no-cli", action="store_true", help="skip the CLI run on the folder as given")
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--docs-image", action="store_true",
                    help="also write the photos with the edge taken to docs/img/servo_edge.png (the README's and docs/measure.md's figure)")
    args = ap.parse_args(argv)
    if not args.data.is_dir():
        raise SystemExit(f"no servo photos at {args.data} (the real data folder is not part of the project)")
    commanded, images = load(args.data)
    head = f"{'run':28s} {'ok':>8s} {'RMS':>7s} {'max':>7s} {'dir':>4s} {'fps':>7s}   (deg vs command; offset + sign fitted)"
    print(f"servo-webcam: {len(images)} photos, {images[0].shape[1]}x{images[0].shape[0]}")
    print(head)
    r, s_ours = ours(images, commanded)
    s_ref = reference(images, commanded)
    print(fmt("ours, commanded order", s_ours, r.fps))
    print(fmt("mask + fitLine (reference)", s_ref))
    print(f"  ours: {r.note}")
    print(f"  ours: {r.summary()}")
    curves = [("ours, commanded order", commanded, s_ours[4]), ("mask + fitLine", commanded, s_ref[4])]
    _edge_figure(images, commanded, r, docs=args.docs_image)
    if not args.no_cli:
        th, ok, cmd_cli, secs, text = cli(args.data)
        s_cli = score(th, ok, cmd_cli)
        print(fmt("ours, CLI on the folder", s_cli, len(th) / secs, "(wall, incl. start-up and decoding)"))
        for line in text.splitlines()[-3:]:
            print(f"  cli: {line}")
        curves.append(("ours, CLI on the folder", cmd_cli, s_cli[4]))
    print()
    print("variants (made here from the photos; text order, JPEG q50 and crop were looked at when rules were made, the others only reported)")
    print(head)
    rows = []
    for name, cmd, imgs in variants(commanded, images, args.quick):
        rv, sv = ours(imgs, cmd)
        sr = reference(imgs, cmd)
        rows.append((name, sv))
        unsure = " [unsure]" if "unsure" in rv.note else ""
        print(fmt(name, sv, rv.fps, f"| reference {100 * sr[0]:.0f} % {sr[1]:.2f} {sr[2]:.2f}{unsure}"))
    shares = np.array([s[0] for _, s in rows])
    rmss = np.array([s[1] for _, s in rows])
    maxs = np.array([s[2] for _, s in rows])
    print(f"spread over {len(rows)} variants: ok {100 * shares.min():.1f}-{100 * shares.max():.1f} %, "
          f"RMS {np.nanmin(rmss):.2f}-{np.nanmax(rmss):.2f} deg (median {np.nanmedian(rmss):.2f}), max up to {np.nanmax(maxs):.2f} deg")
    met = (shares >= 0.95) & (rmss <= 1.5) & (maxs <= 5.0)
    print(f"variants meeting >= 95 % ok, <= 1.5 deg RMS, max <= 5 deg: {int(met.sum())} of {len(rows)}"
          + ("" if met.all() else " (not: " + ", ".join(n for (n, _), m in zip(rows, met) if not m) + ")"))
    _plot(curves)


def _edge_figure(images, commanded, r, shown=(0, 60, 120), docs=False):
    """Photos with the edge the tool took (red: the fitted line; green dots: its edge points)."""
    OUT.mkdir(parents=True, exist_ok=True)
    tiles = []
    for n in shown:
        i = int(np.flatnonzero(commanded == n)[0])
        im = images[i].copy()
        if r.edge_points_px is not None:
            for x, y in np.asarray(r.edge_points_px[i])[::2]:
                cv2.circle(im, (int(round(x)), int(round(y))), 1, (0, 200, 255), -1)
        if r.ok[i]:
            e = np.asarray(r.line_px[i])
            cv2.line(im, tuple(int(v) for v in e[0]), tuple(int(v) for v in e[1]), (0, 0, 255), 2)
        label = f"cmd {n} deg: theta {r.theta_deg[i]:.1f}" if r.ok[i] else f"cmd {n} deg: {r.reasons[i]}"
        cv2.putText(im, label, (10, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 255), 2)
        tiles.append(im[90:390, 140:620])
    paths = [OUT / "vision_real_edge.png"] + ([ROOT / "docs" / "img" / "servo_edge.png"] if docs else [])
    for path in paths:
        cv2.imwrite(str(path), np.hstack(tiles))
        print(f"wrote {path}")


def _plot(curves):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    OUT.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 4))
    for name, cmd, err in curves:
        ax.plot(cmd, err, ".", ms=4, label=name)
    ax.axhspan(-1, 1, color="0.9", zorder=0, label="servo +-1 deg")
    ax.set_xlabel("commanded angle [deg]")
    ax.set_ylabel("error against the command [deg]")
    ax.set_title("servo-webcam photos, no options (offset and sign fitted)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = OUT / "vision_real_error.png"
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
