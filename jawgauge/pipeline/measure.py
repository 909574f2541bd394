"""The measure step: frames → vision's jaw angle per frame → ``angles.csv`` (and a Rerun recording).

Examples
--------
>>> import tempfile, pathlib, cv2, numpy as np
>>> from scipy.special import erf
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> y, x = np.mgrid[0:120, 0:160]
>>> for n, a in enumerate((5.0, 6.0, 7.0)):
...     r = np.radians(a); dd = (x - 80) * np.sin(r) + (y - 60) * np.cos(r)
...     _ = cv2.imwrite(str(d / f"{n:06d}.png"), (60 + 120 * 0.5 * (1 + erf(dd / 1.5))).astype(np.uint8))
>>> res = measure_input(d, fps=10.0, out=d.parent / (d.name + "_angles.csv"))
>>> np.round(res.theta_deg, 2).tolist()
[0.0, 1.0, 2.0]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..frames import open_source
from ..rerun_log import open_run_log
from ..vision.measure import MeasureConfig, MeasureResult, measure_frames

__all__ = ["measure_input", "viewer_image"]


def measure_input(path, config: MeasureConfig = MeasureConfig(), *, fps: float | None = None, out=None, rrd=None, show_progress: bool | None = None) -> MeasureResult:
    """Measure a recording folder, video or image folder; write ``out`` (the angles CSV) and,
    with ``rrd``, a Rerun recording of every frame with its edge points, line and angle."""
    source = open_source(Path(path), fps=fps)
    if rrd is None:
        result = measure_frames(source, config, total=source.n_frames, show_progress=show_progress)
    else:
        result = _measure_with_rerun(source, config, Path(rrd), show_progress)
    if out is not None:
        result.to_csv(out)
    return result


def viewer_image(image) -> np.ndarray:
    """An 8-bit copy of a frame for the viewer (the measurement used all of its bits)."""
    img = np.asarray(image)
    if img.dtype == np.uint16:
        return (img >> 8).astype(np.uint8)
    if img.dtype != np.uint8:
        return np.clip(np.asarray(img, float) * 255.0, 0, 255).astype(np.uint8)
    return img


def _measure_with_rerun(source, config: MeasureConfig, rrd: Path, show_progress) -> MeasureResult:
    """Measure, logging each frame with its overlays into one Rerun recording."""
    with open_run_log(rrd) as log:
        count = [0]

        def log_one(image, m):
            t = m.time_s if np.isfinite(m.time_s) else float(count[0])
            log.log_frame(m.frame, t, viewer_image(image), edge_points_px=m.edge_points_px, edge_line_px=m.line_px if m.ok else None)
            count[0] += 1

        result = measure_frames(source, config, total=source.n_frames, on_frame=log_one, show_progress=show_progress)
        t = np.where(np.isfinite(result.time_s), result.time_s, np.arange(len(result), dtype=float))
        log.log_jaw_angle(t, result.angle_deg, sigma_deg=result.sigma_deg, frame=result.frame)
    return result
