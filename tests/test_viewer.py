"""`jawgauge view`: the default blueprint as Rerun's real web viewer draws it, and analytics off.

The screenshot tests render a small recording (built here through jawgauge.rerun_log)
in headless Chromium with software WebGL and check that every view of the default
blueprint has drawn content. They skip where no Chromium (or websocket-client) is
installed: `apt-get install -y chromium` and the `test` extra bring both.

Where each view is: the viewer lays the blueprint's containers out by their shares
(egui_tiles), between its top bar and its collapsed time panel. Those two are found
in the screenshot as the full-width separator lines nearest the top and the bottom;
the view rectangles follow from the blueprint's own shares (walked from
``default_blueprint()``), and each is checked well inside its borders, below its
title bar. Views in a Tabs container are drawn one at a time, so a second screenshot
shows the other tabs (same blueprint, each Tabs' next tab active).
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import time

import cv2
import numpy as np
import pytest
import rerun.blueprint as rrb

from jawgauge import rerun_log as rl
from jawgauge import viewer
from jawgauge.cli import main
from jawgauge.pipeline.diagnose import log_residuals
from jawgauge.pipeline.evaluate import log_compensation, log_cycle_error_series
from jawgauge.rerun_log import log_drive, log_jaw_angle, log_stage, log_truth

SIZE = (1280, 800)
TITLE_BAR_PX = 24  # a view's title bar (Rerun's default UI scale)
MARGIN_PX = 6  # rectangles from shares are within ~2 px of the viewer's own borders

try:
    CHROMIUM = viewer.find_chromium()
    SKIP = None
except viewer.ViewerError as exc:
    CHROMIUM, SKIP = None, f"no Chromium for the headless viewer ({exc})"
try:
    import websocket  # noqa: F401
except ImportError:
    SKIP = SKIP or "websocket-client is not installed (pip install -e '.[test]')"
needs_chromium = pytest.mark.skipif(SKIP is not None, reason=SKIP or "")


# ------------------------------------------------------------ small recording
def _frame(angle_deg: float, w: int = 160, h: int = 120) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    d = -(x - 30) * np.sin(np.deg2rad(angle_deg)) - (y - 60) * np.cos(np.deg2rad(angle_deg))
    return cv2.GaussianBlur(np.where(d < 0, 40.0, 200.0).astype(np.float32), (0, 0), 1.5).astype(np.uint8)


def build_run(path, blueprint=None):
    """Six seconds of everything the views show, logged through RunLog (≈1 MB)."""
    rng = np.random.default_rng(7)
    t = np.arange(6000) / 1000.0
    w = 2 * np.pi * 0.5
    truth = 19 * np.sin(w * t)
    stage = np.sign(np.cos(w * t))
    t_frame = 0.1 * np.arange(60)
    angle = 19 * np.sin(w * t_frame)
    t_cycle = np.array([1.5, 3.0, 4.5, 6.0])
    with rl.RunLog(path, recording_name="viewer test", blueprint=blueprint) as log:
        log_drive(log, t, 20 * np.sin(w * t), 0.1 * np.cos(w * t) + rng.normal(0, 0.01, t.size), 20 * np.sin(w * t) + 0.3,
                      expected_deg=20 * np.sin(w * t))
        log_truth(log, t, truth)
        log_jaw_angle(log, t_frame, angle, sigma_deg=np.full(60, 0.004), frame=np.arange(60))
        for k in range(60):
            line = np.array([[30.0, 60.0], [150.0, 60.0 - 120 * np.tan(np.deg2rad(angle[k]))]])
            log.log_frame(k, t_frame[k], _frame(angle[k]), rng.uniform(20, 140, (30, 2)), line)
        log_stage(log, t, stage)
        log_stage(log, t, np.sign(np.cos(w * (t - 0.02))), label="true")
        log_compensation(log, t, 2.9 * stage)
        log_cycle_error_series(log, t_cycle, {"none": [3.4, 3.5, 3.3, 3.4], "svm": [0.2, 0.15, 0.17, 0.16],
                                       "oracle": [0.05, 0.04, 0.06, 0.05], "inverse": [0.1, 0.12, 0.09, 0.11]})
        log_residuals(log, t[::20], "angle", np.sin(w * t[::20]), 0.1 * np.sin(3 * w * t[::20]))
        log_residuals(log, t[::20], "current", 0.05 * np.cos(w * t[::20]), 0.01 * np.cos(3 * w * t[::20]))
        for i, msg in enumerate(("measured 60 frames", "found backlash (width_deg=5.8)", "diagnosis verdict: backlash")):
            log.log_text(msg, t_s=2.0 * (i + 1))
    return path


# ------------------------------------------------------------ layout from shares
def view_rects(node, x0, y0, x1, y1, active_only=True):
    """[(view, (x0, y0, x1, y1))] of the views a container tree draws in that rectangle, by its shares."""
    if isinstance(node, rrb.Blueprint):
        node = node.root_container
    if not isinstance(node, rrb.Container):
        return [(node, (x0, y0, x1, y1))]
    kids = list(node.contents)
    kind = str(node.kind).split(".")[-1].lower()
    if kind == "tabs":  # one view at a time, under a tab bar that stands in for its title bar
        active = node.active_tab or 0
        return [r for i, k in enumerate(kids) if i == active or not active_only
                for r in view_rects(k, x0, y0, x1, y1, active_only)]
    shares = node.column_shares if kind == "horizontal" else node.row_shares
    shares = np.asarray(shares if shares is not None else [1] * len(kids), float)
    edges = np.concatenate([[0], np.cumsum(shares) / shares.sum()])
    out = []
    for k, a, b in zip(kids, edges[:-1], edges[1:]):
        if kind == "horizontal":
            out += view_rects(k, x0 + a * (x1 - x0), y0, x0 + b * (x1 - x0), y1, active_only)
        else:
            out += view_rects(k, x0, y0 + a * (y1 - y0), x1, y0 + b * (y1 - y0), active_only)
    return out


def viewport(img):
    """(x0, y0, x1, y1) between the viewer's top bar and its collapsed time panel: full-width separator rows."""
    h = img.shape[0]
    med = np.median(img, axis=1, keepdims=True)
    uniform = (np.abs(img.astype(int) - med).sum(axis=2) < 12).mean(axis=1) > 0.97
    dark_enough = med[:, 0].mean(axis=1) < 245  # a separator, not a blank white row
    rows = np.flatnonzero(uniform & dark_enough)
    top = [r for r in rows if r < h * 0.15]
    bottom = [r for r in rows if r > h * 0.85]
    assert top and bottom, "the viewer's top bar / time panel separators are not in the screenshot (did the viewer load?)"
    return 0, max(top) + 1, img.shape[1], min(bottom)


def inner(img, rect, margin_px=MARGIN_PX):
    """The part of a view inside its borders, below its title bar (plots put extreme values at their edges)."""
    x0, y0, x1, y1 = (int(round(v)) for v in rect)
    return img[y0 + TITLE_BAR_PX + margin_px: y1 - margin_px, x0 + margin_px: x1 - margin_px]


def series_colours(view, data) -> list[tuple[int, int, int]]:
    """The saturated RGB colours the recording styled the view's series with (grey ones would match the grid)."""
    rgb = []
    for path, e in data.items():
        if not any(path == c or (c.endswith("/**") and (path + "/").startswith(c[:-2])) for c in view.contents):
            continue
        for key in ("SeriesLines:colors", "SeriesPoints:colors"):
            for packed in np.atleast_1d(e.static.get(key, [])):
                c = tuple(int(packed) >> s & 0xFF for s in (24, 16, 8))
                if max(c) - min(c) >= 60:
                    rgb.append(c)
    return rgb


def near(region, colours, tol=40):
    """Pixels within ``tol`` (per channel) of any of the RGB ``colours``."""
    bgr = region.astype(int)
    hit = np.zeros(region.shape[:2], bool)
    for r, g, b in colours:
        hit |= (np.abs(bgr - (b, g, r)) <= tol).all(axis=2)
    return hit


def content_score(view, region, data) -> tuple[float, float, str]:
    """(score, threshold, what) of the view's own content in its inner region, by view class."""
    if view.class_identifier == "TimeSeries":
        colours = series_colours(view, data)
        assert colours, f"{view.name}: no coloured series in the recording for {view.contents}: fix the test run"
        cols = near(region, colours).any(axis=0).mean()  # its series span the plot; a legend's dots do not
        return float(cols), 0.5, "share of columns showing its series' colours"
    if view.class_identifier == "2D":
        grey = cv2.cvtColor(region, cv2.COLOR_BGR2GRAY).astype(int)
        far = (np.abs(grey - np.median(grey)) > 40).mean()  # the frame (half dark, half light) on a plain background
        return float(far), 0.05, "share of pixels away from the background"
    if view.class_identifier == "TextLog":
        ink_rows = (cv2.cvtColor(region, cv2.COLOR_BGR2GRAY) < 140).any(axis=1)
        bands = int(np.count_nonzero(np.diff(ink_rows.astype(int)) == 1) + ink_rows[0])
        return float(bands), 3, "text lines (header + messages)"
    raise AssertionError(f"no content check for a {view.class_identifier} view ({view.name}): add one")


def empty_views(img, blueprint, data):
    """Names (with scores) of the views that drew nothing of their own in one screenshot of ``blueprint``."""
    empty = []
    for view, rect in view_rects(blueprint, *viewport(img)):
        score, threshold, what = content_score(view, inner(img, rect), data)
        if score < threshold:
            empty.append(f"{view.name!s}: {what} {score:.3g} < {threshold}")
    return empty


def next_tabs(make=rl.default_blueprint):
    """A fresh ``make()`` with each Tabs container's next tab active (to see the views behind the first).

    (A deep copy of a built Blueprint does not load in the viewer: it falls back to an automatic layout.)
    """
    bp = make()

    def walk(node):
        if isinstance(node, rrb.Container):
            if str(node.kind).split(".")[-1].lower() == "tabs":
                node.active_tab = ((node.active_tab or 0) + 1) % len(node.contents)
            for k in node.contents:
                walk(k)

    walk(bp.root_container)
    return bp


def has_tabs(blueprint) -> bool:
    def walk(node):
        return isinstance(node, rrb.Container) and (
            str(node.kind).split(".")[-1].lower() == "tabs" or any(walk(k) for k in node.contents))
    return walk(blueprint.root_container)


# ------------------------------------------------------------------ fixtures
CONFIG = viewer.ScreenshotConfig(width_px=SIZE[0], height_px=SIZE[1], wait_s=15.0, settle_s=4.0, max_wait_s=120.0)


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    """Screenshots of the small run: its stored default blueprint (through the CLI), then the other tabs.

    Returns (the run read back, [(blueprint, png)], what the CLI printed, the folder).
    """
    folder = tmp_path_factory.mktemp("viewer")
    rrd = build_run(folder / "run.rrd")
    bp = rl.default_blueprint()
    t0 = time.monotonic()
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(printed):
        code = main(["view", str(rrd), "--screenshot", str(folder / "default.png"), "--wait-s", str(CONFIG.wait_s),
                     "--size", f"{SIZE[0]}x{SIZE[1]}"])
    assert code == 0, printed.getvalue()
    out = [(bp, folder / "default.png")]
    if has_tabs(bp):
        other = next_tabs()
        other.save("jawgauge", str(folder / "next-tabs.rbl"))
        out.append((other, viewer.screenshot(rrd, folder / "next-tabs.png", CONFIG, blueprint=folder / "next-tabs.rbl")))
    print(f"viewer screenshots in {time.monotonic() - t0:.0f} s: {[str(p) for _, p in out]}")
    return rl.read_rrd(rrd), out, printed.getvalue(), folder


# --------------------------------------------------------------------- tests
def test_view_rects_follow_the_shares():
    bp = rrb.Blueprint(rrb.Horizontal(rrb.TimeSeriesView(name="a"), rrb.Vertical(
        rrb.TimeSeriesView(name="b"), rrb.TimeSeriesView(name="c"), row_shares=[1, 3]), column_shares=[1, 1]))
    rects = {v.name: r for v, r in view_rects(bp, 0, 0, 100, 200)}
    assert rects == {"a": (0, 0, 50, 200), "b": (50, 0, 100, 50), "c": (50, 50, 100, 200)}


def test_every_view_is_reached_once_across_the_tab_screenshots():
    bp = rl.default_blueprint()
    seen = [v.name for b in ([bp, next_tabs()] if has_tabs(bp) else [bp]) for v, _ in view_rects(b, 0, 0, 1, 1)]
    everything = {v.name for v, _ in view_rects(bp, 0, 0, 1, 1, active_only=False)}
    assert set(seen) == everything


@needs_chromium
def test_every_view_of_the_default_blueprint_draws_something(shots):
    data, pictures, _, _ = shots
    empty = []
    for bp, png in pictures:
        img = cv2.imread(str(png), cv2.IMREAD_COLOR)
        assert img is not None and img.shape[:2] == (SIZE[1], SIZE[0]), png
        empty += [f"{e} (in {png})" for e in empty_views(img, bp, data)]
    assert not empty, "views of the default blueprint rendered empty:\n" + "\n".join(empty)


@needs_chromium
def test_an_empty_view_is_detected(shots):
    """The check is not vacuous: blank regions, and each time series' region in another view's place, count as empty."""
    data, pictures, _, _ = shots
    bp, png = pictures[0]
    img = cv2.imread(str(png), cv2.IMREAD_COLOR)
    rects = view_rects(bp, *viewport(img))
    blank = np.full((200, 300, 3), 255, np.uint8)
    for view, _ in rects:
        score, threshold, _ = content_score(view, blank, data)
        assert score < threshold, view.name
    by_name = {v.name: (v, r) for v, r in rects}
    current, current_rect = by_name["Motor current [A]"]
    stage, stage_rect = by_name["Movement stage"]
    assert content_score(current, inner(img, stage_rect), data)[0] < 0.5  # red current is not in the stage view
    assert content_score(stage, inner(img, current_rect), data)[0] < 0.5


@needs_chromium
def test_view_screenshot_command_writes_the_png_whole(shots):
    _, pictures, printed, folder = shots
    assert "wrote" in printed and str(pictures[0][1]) in printed
    assert cv2.imread(str(pictures[0][1])).shape[:2] == (SIZE[1], SIZE[0])
    assert not [p.name for p in folder.iterdir() if p.name.startswith(".")], "a temp file was left beside the PNGs"
    umask = os.umask(0)
    os.umask(umask)
    assert pictures[0][1].stat().st_mode & 0o777 == 0o666 & ~umask  # an ordinary file, not a private temp file


# ------------------------------------------------------------- no Chromium, bad input
def test_screenshot_without_chromium_names_the_fix(tmp_path, monkeypatch, capsys):
    rrd = build_run(tmp_path / "run.rrd")
    monkeypatch.setattr(viewer.shutil, "which", lambda name: None)
    out = tmp_path / "x.png"
    assert main(["view", str(rrd), "--screenshot", str(out)]) == 1
    err = capsys.readouterr().err
    assert "apt-get install -y chromium" in err and "--chromium" in err
    assert not out.exists()


def test_screenshot_bad_size_and_name(tmp_path, capsys):
    rrd = build_run(tmp_path / "run.rrd")
    assert main(["view", str(rrd), "--screenshot", str(tmp_path / "x.png"), "--size", "big"]) == 2
    assert "WIDTHxHEIGHT" in capsys.readouterr().err
    assert main(["view", str(rrd), "--screenshot", str(tmp_path / "x.jpg")]) == 2
    assert ".png" in capsys.readouterr().err


# ------------------------------------------------------------------ analytics
def test_viewer_environment_turns_analytics_off_for_the_child_only(tmp_path):
    base = {"PATH": "/usr/bin", "FORCE_RERUN_ANALYTICS": "1"}
    env = viewer.viewer_environment(tmp_path, base=base, platform="linux")
    assert "FORCE_RERUN_ANALYTICS" not in env and env["XDG_CONFIG_HOME"] == str(tmp_path)
    assert '"analytics_enabled": false' in (tmp_path / "rerun" / "analytics.json").read_text()
    assert base == {"PATH": "/usr/bin", "FORCE_RERUN_ANALYTICS": "1"}  # not changed
    mac = viewer.viewer_environment(tmp_path / "m", base=base, platform="darwin")
    assert mac["CI"] == "1" and "XDG_CONFIG_HOME" not in mac and "FORCE_RERUN_ANALYTICS" not in mac
    assert viewer.viewer_environment(tmp_path / "on", analytics=True, base=base) == base


def _viewer_log(env, rrd, seconds=4.0) -> str:
    env = dict(env, RUST_LOG="re_analytics=debug")
    cmd = viewer.viewer_command(rrd, web=True, port=viewer.free_port(), web_port=viewer.free_port(), open_browser=False)
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    time.sleep(seconds)
    p.terminate()
    return p.communicate(timeout=20)[0].decode("utf-8", "replace")


@pytest.mark.skipif(not viewer.rerun_binary().exists(), reason="no bundled Rerun viewer")
def test_the_real_viewer_reads_analytics_off(tmp_path):
    """Rerun 0.41 itself says so: its config reads disabled, and its log says why."""
    rrd = build_run(tmp_path / "run.rrd")
    not_ci = {k: v for k, v in os.environ.items() if k != "CI"}  # CI runs set CI, which Rerun reports first
    env = viewer.viewer_environment(tmp_path / "cfg", base=not_ci, platform="linux")
    config = subprocess.run([str(viewer.rerun_binary()), "analytics", "config"], env=env, capture_output=True,
                            text=True, timeout=30)
    assert '"analytics_enabled": false' in config.stdout, config.stdout + config.stderr
    assert "Analytics disabled by configuration" in _viewer_log(env, rrd)
    ci = viewer.viewer_environment(tmp_path / "ci", base=not_ci, platform="darwin")  # the fallback where XDG is not followed
    assert "Analytics disabled on CI" in _viewer_log(ci, rrd)


def test_view_passes_analytics_off_to_the_viewer(tmp_path, monkeypatch, capsys):
    rrd = build_run(tmp_path / "run.rrd")
    seen = []

    def fake_start(cmd, **kwargs):
        seen.append((cmd, os.environ.get("XDG_CONFIG_HOME"), os.environ.get("CI"), os.environ.get("FORCE_RERUN_ANALYTICS")))
        return viewer.start_child(["true"], **kwargs)  # a real child that ends at once, in place of the viewer

    monkeypatch.setenv("FORCE_RERUN_ANALYTICS", "1")
    monkeypatch.setattr("jawgauge.commands.view.start_child", fake_start)
    monkeypatch.setattr("jawgauge.commands.view._has_display", lambda: True)
    assert main(["view", str(rrd)]) == 0
    cmd, xdg, ci, force = seen[-1]
    assert force is None and (xdg is not None or ci == "1")
    assert os.environ["FORCE_RERUN_ANALYTICS"] == "1"  # our own environment is back as it was
    assert main(["view", str(rrd), "--analytics", "--web"]) == 0
    assert seen[-1][3] == "1"  # opted in: the user's environment as is
    assert "Rerun analytics as you set them" in capsys.readouterr().out


def test_chromium_is_confined_to_localhost():
    cmd = viewer.chromium_command("chromium", "/tmp/p", 800, 600)
    assert "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1" in cmd
    for flag in ("--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--disable-quic"):
        assert flag in cmd
