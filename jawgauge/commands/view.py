"""``jawgauge view FILE.rrd``: open a run in the Rerun viewer bundled with rerun-sdk.

The viewer's servers are bound to 127.0.0.1 (Rerun's own default is 0.0.0.0,
i.e. every interface), so a run is never exposed to the network. ``--web``
serves the web viewer instead of opening a window, for machines without a
display (open the printed http://127.0.0.1 address in a browser, e.g. through
an SSH tunnel).
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

from ..io import InputError

BIND_ADDRESS = "127.0.0.1"
DEFAULT_WEB_PORT = 9090


def rerun_binary() -> Path:
    """Path of the viewer executable shipped inside the rerun-sdk wheel (package ``rerun_cli``)."""
    import rerun_cli

    folder = Path(rerun_cli.__file__).parent
    if sys.platform == "darwin" and (folder / "Rerun.app").exists():
        return folder / "Rerun.app" / "Contents" / "MacOS" / "Rerun"
    return folder / ("rerun.exe" if sys.platform.startswith("win") else "rerun")


def viewer_command(path, *, web: bool = False, port: int | None = None, web_port: int = DEFAULT_WEB_PORT) -> list[str]:
    """The command line that opens ``path`` in the bundled viewer, bound to localhost.

    Examples
    --------
    >>> viewer_command("run.rrd")[1:]
    ['run.rrd', '--bind', '127.0.0.1']
    >>> viewer_command("run.rrd", web=True, web_port=9000)[3:]
    ['127.0.0.1', '--web-viewer', '--web-viewer-port', '9000']
    """
    cmd = [str(rerun_binary()), str(path), "--bind", BIND_ADDRESS]
    if port is not None:
        cmd += ["--port", str(port)]
    if web:
        cmd += ["--web-viewer", "--web-viewer-port", str(web_port)]
    return cmd


def _has_display() -> bool:
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or os.environ.get("WAYLAND_SOCKET"))


def register(sub):
    p = sub.add_parser("view", help="open a .rrd run in the Rerun viewer (bound to localhost)")
    p.add_argument("file", help="a .rrd recording (e.g. written with --rrd)")
    p.add_argument("--web", action="store_true", help="serve the web viewer on http://127.0.0.1 instead of a window")
    p.add_argument("--web-port", type=int, default=DEFAULT_WEB_PORT, help="HTTP port of the web viewer (0 = any free port)")
    p.add_argument("--port", type=int, default=None, help="gRPC port of the viewer's server (default: Rerun's 9876)")
    p.add_argument("--dry-run", action="store_true", help="check the file and print the viewer command, do not start it")
    p.add_argument("--json", action="store_true", help="print the check and the command as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..rerun_log import rrd_info

    path = Path(args.file)
    if path.suffix != ".rrd":
        raise InputError(path, "not a .rrd file", "pass a Rerun recording ending in .rrd (written with --rrd)")
    info = rrd_info(path)  # InputError for a missing, truncated or foreign file
    if not info["recordings"]:
        raise InputError(path, "the file holds no recording (only a blueprint?)", "pass the .rrd of a run, not a .rbl layout")
    binary = rerun_binary()
    if not binary.exists():
        print(f"jawgauge view: error: the Rerun viewer is missing at {binary}; reinstall rerun-sdk 0.41", file=sys.stderr)
        return 1
    cmd = viewer_command(path, web=args.web, port=args.port, web_port=args.web_port)
    summary = {
        "file": str(path),
        "recordings": len(info["recordings"]),
        "recording_name": info["recording_name"],
        "blueprint": bool(info["blueprints"]),
        "bind": BIND_ADDRESS,
        "mode": "web" if args.web else "native",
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
    if args.dry_run:
        if not args.json:
            print(shlex.join(cmd))
            print(f"view: {path.name}: {summary['recordings']} recording(s), {layout}; would start the {where}")
        return 0
    if not args.web and not _has_display():
        print(
            f"jawgauge view: error: no display here (DISPLAY / WAYLAND_DISPLAY unset), so no viewer window can open. "
            f"Fix: run `jawgauge view {shlex.quote(str(path))} --web` and open http://{BIND_ADDRESS}:{args.web_port} in a browser",
            file=sys.stderr,
        )
        return 1
    if not args.json:
        print(f"view: {path.name}: {summary['recordings']} recording(s), {layout}; starting the {where} (Ctrl-C stops it)")
    return subprocess.call(cmd)
