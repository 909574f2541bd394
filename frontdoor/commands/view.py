"""``jawgauge view FILE.rrd``: open a run in the Rerun viewer bundled with rerun-sdk, or screenshot it.

The viewer's servers are bound to 127.0.0.1 (Rerun's own default is 0.0.0.0,
i.e. every interface), so a run is never exposed to the network. ``--web``
serves the web viewer instead of opening a window, for machines without a
display (open the printed http://127.0.0.1 address in a browser, e.g. through
an SSH tunnel). ``--screenshot OUT.png`` renders the recording's default
blueprint in the web viewer under headless Chromium and writes a PNG.

Rerun's usage analytics are off for the viewer this starts unless
``--analytics`` is given (see :mod:`jawgauge.viewer`). The library side lives in
:mod:`jawgauge.viewer`; this module parses arguments and prints.
"""

from __future__ import annotations

import json
import os
import shlex
import signal
import sys
import tempfile
from pathlib import Path

from ..viewer import (
    BIND_ADDRESS,
    DEFAULT_WEB_PORT,
    ScreenshotConfig,
    Stopped,
    ViewerError,
    check_rrd,
    parse_size,
    rerun_binary,
    scoped_environment,
    screenshot,
    start_child,
    stop_child,
    stopping_on_signals,
    viewer_command,
    viewer_environment,
)

__all__ = ["BIND_ADDRESS", "DEFAULT_WEB_PORT", "rerun_binary", "viewer_command", "register", "run"]

WEB_ANALYTICS_NOTE = (
    "note: the web viewer page runs in your browser, and Rerun 0.41 sends its usage events from there "
    "(to tel.rerun.io) whatever this process is set to; the native viewer (without --web) sends none unless --analytics"
)


def _has_display() -> bool:
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or os.environ.get("WAYLAND_SOCKET"))


def register(sub):
    p = sub.add_parser("view", help="open a .rrd run in the Rerun viewer (bound to localhost), or screenshot it")
    p.add_argument("file", help="a .rrd recording (e.g. written with --rrd)")
    p.add_argument("--web", action="store_true", help="serve the web viewer on http://127.0.0.1 instead of a window")
    p.add_argument("--web-port", type=int, default=DEFAULT_WEB_PORT, help="HTTP port of the web viewer (0 = any free port)")
    p.add_argument("--port", type=int, default=None, help="gRPC port of the viewer's server (default: Rerun's 9876)")
    p.add_argument(
        "--screenshot",
        metavar="OUT.png",
        default=None,
        help="render the default blueprint in headless Chromium and write a PNG (needs chromium and websocket-client)",
    )
    p.add_argument("--wait-s", type=float, default=ScreenshotConfig.wait_s, help="with --screenshot: seconds to let the viewer load and draw before the first capture")
    p.add_argument("--size", default=f"{ScreenshotConfig.width_px}x{ScreenshotConfig.height_px}", help="with --screenshot: page size WIDTHxHEIGHT in pixels")
    p.add_argument("--chromium", default=None, help="with --screenshot: the Chromium executable (default: chromium on the PATH)")
    p.add_argument(
        "--analytics",
        action="store_true",
        help="let the Rerun viewer send its usage analytics (off by default; then Rerun follows your own `rerun analytics` setting)",
    )
    p.add_argument("--dry-run", action="store_true", help="check the file and print the viewer command, do not start it")
    p.add_argument("--json", action="store_true", help="print the check and the command as JSON")
    p.set_defaults(func=run)


def _run_screenshot(args, path: Path) -> int:
    try:
        width, height = parse_size(args.size)
        config = ScreenshotConfig(
            width_px=width,
            height_px=height,
            wait_s=args.wait_s,
            max_wait_s=max(ScreenshotConfig.max_wait_s, args.wait_s),
            chromium=args.chromium,
            analytics=args.analytics,
        )
    except ValueError as exc:
        print(f"jawgauge view: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.screenshot)
    if out.suffix.lower() != ".png":
        print(f"jawgauge view: error: {out}: the screenshot is a PNG. Fix: give a file name ending in .png", file=sys.stderr)
        return 2
    if not args.json:
        print(f"view: {path.name}: rendering the default blueprint headless at {width}x{height} (about {config.wait_s:.0f} s or more)…")
    try:
        with stopping_on_signals():
            screenshot(path, out, config, checked=True)
    except Stopped as stop:
        print(f"jawgauge view: stopped by {signal.Signals(stop.signum).name}; the viewer and Chromium were stopped too, no screenshot was written", file=sys.stderr)
        return 128 + stop.signum
    except ViewerError as exc:
        print(f"jawgauge view: error: {exc.said('--chromium PATH')}", file=sys.stderr)  # the only parameter a ViewerError names
        return 1
    summary = {"file": str(path), "screenshot": str(out), "size": [width, height], "analytics": args.analytics}
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"view: {path.name}: wrote {out} ({width}x{height}, {out.stat().st_size / 1024:.0f} KiB)")
    return 0


def run(args) -> int:
    path = Path(args.file)
    info = check_rrd(path)  # InputError for a missing, truncated, foreign or blueprint-only file
    binary = rerun_binary()
    if not binary.exists():
        print(f"jawgauge view: error: the Rerun viewer is missing at {binary}; reinstall rerun-sdk 0.41", file=sys.stderr)
        return 1
    if args.screenshot is not None and not args.dry_run:
        return _run_screenshot(args, path)
    cmd = viewer_command(path, web=args.web, port=args.port, web_port=args.web_port)
    summary = {
        "file": str(path),
        "recordings": len(info["recordings"]),
        "recording_name": info["recording_name"],
        "blueprint": bool(info["blueprints"]),
        "bind": BIND_ADDRESS,
        "mode": "web" if args.web else "native",
        "analytics": args.analytics,
        "command": cmd,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    if args.web:
        port_text = str(args.web_port) if args.web_port else "<free port, printed by Rerun>"
        where = f"web viewer on http://{BIND_ADDRESS}:{port_text}"
    else:
        where = "native viewer"
    layout = "default blueprint" if summary["blueprint"] else "no blueprint stored (viewer lays it out)"
    analytics = "Rerun analytics as you set them (--analytics)" if args.analytics else "Rerun analytics off"
    if args.dry_run:
        if not args.json:
            print(shlex.join(cmd))
            print(f"view: {path.name}: {summary['recordings']} recording(s), {layout}; would start the {where}, {analytics}")
        return 0
    if not args.web and not _has_display():
        print(
            f"jawgauge view: error: no display here (DISPLAY / WAYLAND_DISPLAY unset), so no viewer window can open. "
            f"Fix: run `jawgauge view {shlex.quote(str(path))} --web` and open http://{BIND_ADDRESS}:{args.web_port} in a browser, "
            f"or `jawgauge view {shlex.quote(str(path))} --screenshot run.png` for a picture",
            file=sys.stderr,
        )
        return 1
    if not args.json:
        print(f"view: {path.name}: {summary['recordings']} recording(s), {layout}; starting the {where}, {analytics} (Ctrl-C stops it)")
        if args.web and not args.analytics:
            print(f"view: {WEB_ANALYTICS_NOTE}")
    with tempfile.TemporaryDirectory(prefix="jawgauge-rerun-config-") as config_dir:
        env = viewer_environment(config_dir, analytics=args.analytics)
        # The viewer inherits this environment (analytics off) for as long as it runs; ours is restored after.
        with scoped_environment(env), stopping_on_signals():
            viewer = start_child(cmd)
            try:
                return viewer.wait()
            except Stopped as stop:
                print(f"jawgauge view: stopped by {signal.Signals(stop.signum).name}; the viewer was stopped too", file=sys.stderr)
                return 128 + stop.signum
            finally:
                stop_child(viewer)  # on every way out (Ctrl-C, SIGTERM, SIGHUP): no viewer left holding the ports
