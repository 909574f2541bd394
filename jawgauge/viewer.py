"""Rerun's viewer for a run: its command line, its environment (analytics off), a headless screenshot.

``jawgauge view`` opens the viewer bundled with rerun-sdk (package ``rerun_cli``)
on a .rrd, bound to 127.0.0.1. This module is the library side of it:

* :func:`viewer_command` — the command line of the bundled viewer;
* :func:`viewer_environment` — the environment the viewer runs in. Unless the
  user opts in, Rerun's usage analytics are off for that process only (the
  user's own Rerun configuration is never touched);
* :func:`screenshot` — renders the recording's default blueprint in Rerun's
  real web viewer under headless Chromium (software WebGL) and writes a PNG.

How analytics are turned off
----------------------------
Rerun 0.41 has no command-line switch or environment variable that turns its
analytics off. Its native process (the one ``jawgauge view`` starts) reads
``analytics.json`` from its configuration folder (``rerun analytics config``
prints where); that folder follows ``XDG_CONFIG_HOME`` on Linux and the BSDs.
There the viewer gets a private, throw-away configuration folder whose
``analytics.json`` says ``"analytics_enabled": false`` (its log then says
"Analytics disabled by configuration"). Where the folder does not follow
``XDG_CONFIG_HOME`` (macOS, Windows) the viewer gets ``CI=1``, for which Rerun
0.41 also turns analytics off ("Analytics disabled on CI").
``FORCE_RERUN_ANALYTICS`` is removed in both cases.

The *web* viewer is a WebAssembly page that runs in the browser, and Rerun 0.41
sends its usage events from there (to ``tel.rerun.io``) whatever the serving
process is configured to; nothing on the serving side turns that off. The
headless browser of :func:`screenshot` therefore resolves no host but
127.0.0.1, so it reaches nothing but the local viewer.

Examples
--------
>>> cmd = viewer_command("run.rrd")
>>> cmd[1:]
['run.rrd', '--bind', '127.0.0.1']
>>> parse_size("1600x1000")
(1600, 1000)
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path

from .io import InputError, atomic_write_bytes

__all__ = [
    "BIND_ADDRESS",
    "DEFAULT_WEB_PORT",
    "CHROMIUM_NAMES",
    "ViewerError",
    "ScreenshotConfig",
    "check_rrd",
    "rerun_binary",
    "viewer_command",
    "viewer_environment",
    "scoped_environment",
    "Stopped",
    "stopping_on_signals",
    "start_child",
    "stop_child",
    "find_chromium",
    "chromium_command",
    "free_port",
    "parse_size",
    "screenshot",
]

BIND_ADDRESS = "127.0.0.1"
DEFAULT_WEB_PORT = 9090

#: Executable names tried, in order, when no Chromium is given.
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome")

#: How to get a Chromium, printed when none is found.
CHROMIUM_FIX = (
    "install Chromium (Debian/Ubuntu: `apt-get install -y chromium`), "
    "or pass its executable with {name}"
)


class ViewerError(RuntimeError):
    """The viewer or the headless browser could not be started or did not answer; the message names the fix.

    A fix that is to give a parameter (``chromium``) writes it as ``{name}``:
    from Python that reads as the parameter, and :meth:`said` gives the text
    with the front door's flag there.

    Examples
    --------
    >>> e = ViewerError("no Chromium. Fix: pass it as {name}", parameter="chromium")
    >>> str(e), e.said()
    ('no Chromium. Fix: pass it as chromium', 'no Chromium. Fix: pass it as --chromium')
    """

    def __init__(self, message: str, *, parameter: str | None = None):
        self.message, self.parameter = message, parameter
        super().__init__(message.replace("{name}", parameter) if parameter else message)

    def said(self, flag: str | None = None) -> str:
        """The message for the command line: the parameter becomes ``flag`` (default ``--`` + the parameter)."""
        if not self.parameter:
            return str(self)
        return self.message.replace("{name}", flag or "--" + self.parameter.replace("_", "-"))


@dataclass(frozen=True)
class ScreenshotConfig:
    """How :func:`screenshot` renders a recording.

    Parameters
    ----------
    width_px, height_px : int
        Size of the page (CSS pixels at scale 1), i.e. of the PNG.
    wait_s : float
        Real time to wait after the page starts loading, before the first capture.
        The viewer is WebAssembly drawn by a software rasterizer: 30–60 s on two cores.
    settle_s : float
        After ``wait_s``, capture again every ``settle_s`` seconds until two captures
        in a row are identical (the recording has finished streaming in); 0 takes
        the first capture.
    max_wait_s : float
        Never wait longer than this in all; the last capture is kept then.
    chromium : str or None
        Chromium executable; None looks for :data:`CHROMIUM_NAMES` on the PATH.
    analytics : bool
        Let the spawned Rerun process send usage analytics (default off).
    start_timeout_s : float
        How long the viewer and the browser may take to start listening.

    Examples
    --------
    >>> ScreenshotConfig(width_px=800, height_px=500).wait_s
    45.0
    """

    width_px: int = 1600
    height_px: int = 1000
    wait_s: float = 45.0
    settle_s: float = 5.0
    max_wait_s: float = 300.0
    chromium: str | None = None
    analytics: bool = False
    start_timeout_s: float = 30.0

    def __post_init__(self):
        for name in ("width_px", "height_px"):
            v = getattr(self, name)
            if not isinstance(v, int) or not 200 <= v <= 8000:
                raise ValueError(f"{name} must be an integer from 200 to 8000 pixels, not {v!r}")
        if not (self.wait_s >= 0 and self.settle_s >= 0 and self.start_timeout_s > 0):
            raise ValueError("wait_s and settle_s must be ≥ 0 and start_timeout_s > 0 seconds")
        if not self.max_wait_s >= self.wait_s:
            raise ValueError(f"max_wait_s ({self.max_wait_s}) must be at least wait_s ({self.wait_s})")


# ------------------------------------------------------------ the viewer itself
def rerun_binary() -> Path:
    """Path of the viewer executable shipped inside the rerun-sdk wheel (package ``rerun_cli``).

    Examples
    --------
    >>> rerun_binary().name in ("rerun", "rerun.exe", "Rerun")
    True
    """
    import rerun_cli

    folder = Path(rerun_cli.__file__).parent
    if sys.platform == "darwin" and (folder / "Rerun.app").exists():
        return folder / "Rerun.app" / "Contents" / "MacOS" / "Rerun"
    return folder / ("rerun.exe" if sys.platform.startswith("win") else "rerun")


def viewer_command(
    path,
    *,
    web: bool = False,
    port: int | None = None,
    web_port: int = DEFAULT_WEB_PORT,
    open_browser: bool = True,
) -> list[str]:
    """The command line that opens ``path`` in the bundled viewer, bound to localhost.

    ``web=True`` serves the web viewer over HTTP on ``web_port`` (and the data over
    gRPC on ``port``); with ``open_browser=False`` Rerun does not try to open a
    browser itself (``--serve-web`` instead of ``--web-viewer``).

    Examples
    --------
    >>> viewer_command("run.rrd")[1:]
    ['run.rrd', '--bind', '127.0.0.1']
    >>> viewer_command("run.rrd", web=True, web_port=9000)[3:]
    ['127.0.0.1', '--web-viewer', '--web-viewer-port', '9000']
    >>> viewer_command("run.rrd", web=True, port=9877, web_port=9000, open_browser=False)[3:]
    ['127.0.0.1', '--port', '9877', '--serve-web', '--web-viewer-port', '9000']
    """
    cmd = [str(rerun_binary()), str(path), "--bind", BIND_ADDRESS]
    if port is not None:
        cmd += ["--port", str(port)]
    if web:
        cmd += ["--web-viewer" if open_browser else "--serve-web", "--web-viewer-port", str(web_port)]
    return cmd


def _config_follows_xdg(platform: str) -> bool:
    """Whether Rerun's configuration folder follows ``XDG_CONFIG_HOME`` (the Rust ``directories`` crate)."""
    return not (platform == "darwin" or platform.startswith("win"))


def viewer_environment(config_dir, *, analytics: bool = False, base=None, platform: str | None = None) -> dict[str, str]:
    """The environment for the viewer process: ``base`` (default ``os.environ``) with analytics off unless asked.

    With ``analytics=False`` on Linux it writes ``config_dir/rerun/analytics.json``
    (``"analytics_enabled": false``) and points ``XDG_CONFIG_HOME`` at
    ``config_dir``; elsewhere it sets ``CI=1``. ``FORCE_RERUN_ANALYTICS`` is
    dropped either way. ``config_dir`` must live as long as the viewer does (a
    temporary folder). With ``analytics=True`` the environment is ``base`` as is,
    and Rerun follows the user's own setting (``rerun analytics enable|disable``).

    Examples
    --------
    >>> import tempfile
    >>> env = viewer_environment(tempfile.mkdtemp(), base={"FORCE_RERUN_ANALYTICS": "1"}, platform="linux")
    >>> "FORCE_RERUN_ANALYTICS" in env, Path(env["XDG_CONFIG_HOME"], "rerun", "analytics.json").is_file()
    (False, True)
    >>> viewer_environment("unused", analytics=True, base={"A": "1"})
    {'A': '1'}
    """
    env = dict(os.environ if base is None else base)
    if analytics:
        return env
    env.pop("FORCE_RERUN_ANALYTICS", None)
    if _config_follows_xdg(sys.platform if platform is None else platform):
        folder = Path(config_dir) / "rerun"
        folder.mkdir(parents=True, exist_ok=True)
        config = {
            "analytics_enabled": False,
            "analytics_id": "jawgauge-analytics-off",
            "metadata": {},
            "config_file_path": str(folder / "analytics.json"),
            "data_dir_path": str(Path(config_dir) / "analytics-data"),
        }
        (folder / "analytics.json").write_text(json.dumps(config, indent=2) + "\n", encoding="utf-8")
        env["XDG_CONFIG_HOME"] = str(Path(config_dir))
    else:
        env["CI"] = "1"
    return env


@contextlib.contextmanager
def scoped_environment(env: dict[str, str]):
    """Make ``os.environ`` exactly ``env`` inside the block, and restore it exactly afterwards.

    For starting a child with a plain ``subprocess.call(cmd)`` (which inherits
    ``os.environ``); anything else should pass ``env=`` to the child instead.

    Examples
    --------
    >>> with scoped_environment({**os.environ, "JAWGAUGE_DOCTEST": "1"}):
    ...     os.environ["JAWGAUGE_DOCTEST"]
    '1'
    >>> "JAWGAUGE_DOCTEST" in os.environ
    False
    """
    saved = dict(os.environ)
    try:
        os.environ.clear()
        os.environ.update(env)
        yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


# ---------------------------------------------------------------- Chromium
def find_chromium(explicit=None) -> Path:
    """The Chromium executable: ``explicit`` if given, else the first of :data:`CHROMIUM_NAMES` on the PATH.

    Raises :class:`ViewerError` naming the fix when there is none.

    Examples
    --------
    >>> try:
    ...     find_chromium("/nonexistent/chromium")
    ... except ViewerError as exc:
    ...     "apt-get install -y chromium" in str(exc)
    True
    """
    if explicit is not None:
        p = Path(explicit)
        found = shutil.which(str(p)) if not p.is_file() else str(p)
        if found is None:
            raise ViewerError(f"no Chromium executable at {explicit}. Fix: {CHROMIUM_FIX}", parameter="chromium")
        return Path(found)
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found is not None:
            return Path(found)
    raise ViewerError(
        f"no Chromium found on the PATH (tried {', '.join(CHROMIUM_NAMES)}); a screenshot needs a headless "
        f"Chromium. Fix: {CHROMIUM_FIX}", parameter="chromium"
    )


def chromium_command(chromium, user_data_dir, width_px: int, height_px: int) -> list[str]:
    """Headless Chromium with software WebGL, a DevTools port of its choosing, confined to 127.0.0.1.

    ``--remote-debugging-port=0`` makes Chromium pick a free port and write it to
    ``user_data_dir/DevToolsActivePort``. The host resolver maps every name but
    127.0.0.1 to nothing, so the page reaches only the local viewer (no fonts,
    update checks or analytics from the browser).

    Examples
    --------
    >>> cmd = chromium_command("chromium", "/tmp/profile", 1600, 1000)
    >>> "--headless=new" in cmd and "--use-angle=swiftshader" in cmd and cmd[-1]
    'about:blank'
    """
    return [
        str(chromium),
        "--headless=new",
        "--no-sandbox",  # runs as root in containers and CI
        "--use-angle=swiftshader",
        "--enable-unsafe-swiftshader",
        f"--window-size={width_px},{height_px}",
        "--remote-debugging-port=0",
        "--remote-debugging-address=127.0.0.1",
        f"--user-data-dir={user_data_dir}",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-quic",
        "--no-first-run",
        "--no-default-browser-check",
        "--disable-extensions",
        "--mute-audio",
        "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
        "about:blank",
    ]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (the OS picks it).

    Examples
    --------
    >>> 0 < free_port() < 65536
    True
    """
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((BIND_ADDRESS, 0))
        return int(s.getsockname()[1])


def parse_size(text: str) -> tuple[int, int]:
    """``"WxH"`` → ``(W, H)`` in pixels.

    Examples
    --------
    >>> parse_size("1280x800")
    (1280, 800)
    """
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise ValueError(f"size {text!r} must be WIDTHxHEIGHT in pixels, e.g. 1600x1000") from None
    return w, h


# ------------------------------------------------------------ DevTools client
class _DevTools:
    """A DevTools-protocol session on one page, over ``websocket-client``."""

    def __init__(self, ws_url: str, timeout_s: float):
        import websocket  # websocket-client

        self._ws = websocket.create_connection(ws_url, timeout=timeout_s, suppress_origin=True)
        self._id = 0
        self.events: list[dict] = []

    def call(self, method: str, **params) -> dict:
        self._id += 1
        self._ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        while True:
            msg = json.loads(self._ws.recv())
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise ViewerError(f"Chromium refused {method}: {msg['error'].get('message', msg['error'])}")
                return msg.get("result", {})
            self.events.append(msg)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._ws.close()


def _websocket_errors() -> type:
    import websocket

    return websocket.WebSocketException


def _wait_for(what: str, timeout_s: float, poll, alive=None):
    """Call ``poll()`` until it returns something other than None; ViewerError after ``timeout_s``."""
    t_end = time.monotonic() + timeout_s
    while True:
        if alive is not None:
            alive()
        value = poll()
        if value is not None:
            return value
        if time.monotonic() > t_end:
            raise ViewerError(f"{what} did not come up within {timeout_s:.0f} s")
        time.sleep(0.2)


def _http_ok(url: str):
    try:
        with urllib.request.urlopen(url, timeout=2) as resp:  # only ever 127.0.0.1
            return resp.read() if resp.status == 200 else None
    except OSError:
        return None


def _capture_settled(devtools: _DevTools, config: ScreenshotConfig, alive) -> bytes:
    """Wait ``wait_s``, then capture every ``settle_s`` until two captures in a row are the same picture.

    The viewer streams a large recording in for a while after it is drawn first;
    a settled picture is one that stopped changing. Gives up waiting at
    ``max_wait_s`` and returns the last capture.
    """
    t0 = time.monotonic()

    def sleep_until(t):
        while time.monotonic() < t:
            alive()
            time.sleep(min(0.5, max(0.0, t - time.monotonic())))

    sleep_until(t0 + config.wait_s)
    previous = None
    while True:
        png = base64.b64decode(devtools.call("Page.captureScreenshot", format="png")["data"])
        if png == previous or config.settle_s <= 0 or time.monotonic() - t0 + config.settle_s > config.max_wait_s:
            return png
        previous = png
        sleep_until(time.monotonic() + config.settle_s)


def _tail(path: Path, n: int = 15) -> str:
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return ""
    return "\n".join(lines[-n:])


class Stopped(KeyboardInterrupt):
    """SIGTERM or SIGHUP while a viewer runs (inside :func:`stopping_on_signals`): raised as Ctrl-C is, so that the
    way out stops the children; ``signum`` is the signal (exit code ``128 + signum``)."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


@contextlib.contextmanager
def stopping_on_signals():
    """Inside the block SIGTERM and SIGHUP raise :class:`Stopped` (SIGINT raises KeyboardInterrupt anyway), so a
    ``finally`` that stops a child runs on every signal a user or a service manager sends; the handlers are restored after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame):
        raise Stopped(signum)

    before = {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)


def _die_with_parent() -> None:  # pragma: no cover  (runs in the child, between fork and exec)
    # PR_SET_PDEATHSIG = 1: the kernel sends the child SIGTERM when this process ends, however it ends (even SIGKILL)
    import ctypes

    ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)


def start_child(cmd, **popen_kwargs) -> subprocess.Popen:
    """``subprocess.Popen(cmd, ...)`` for a child that must not outlive us (the viewer, Chromium).

    It leads its own process group, which :func:`stop_child` ends as a whole
    (Chromium's helper processes too); on Linux the kernel also ends it if this
    process dies without cleaning up.
    """
    extra = {"start_new_session": True}
    if sys.platform.startswith("linux"):
        extra["preexec_fn"] = _die_with_parent
    return subprocess.Popen(cmd, **popen_kwargs, **extra)


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def stop_child(proc: subprocess.Popen | None, timeout_s: float = 10.0) -> None:
    """End a :func:`start_child` child and its process group: SIGTERM, then SIGKILL after ``timeout_s``."""
    if proc is None:
        return
    if proc.poll() is None:
        _signal_group(proc, signal.SIGTERM)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            _signal_group(proc, signal.SIGKILL)
            proc.wait(timeout=timeout_s)
    _signal_group(proc, signal.SIGKILL)  # helpers left in its group once it has gone


def _processes_naming(marker: str) -> list[int]:
    """Live processes whose command line contains ``marker`` (Linux ``/proc``; elsewhere none are found)."""
    found = []
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            if marker.encode() in (entry / "cmdline").read_bytes():
                found.append(int(entry.name))
        except OSError:  # gone meanwhile, or not ours to read
            continue
    return [pid for pid in found if pid != os.getpid()]


def end_stragglers(marker: str, timeout_s: float = 5.0) -> None:
    """Wait for the processes naming ``marker`` to end, and end those still there after a second.

    Chromium starts some helpers in process groups of their own, which :func:`stop_child` does not
    reach; they end when they notice the browser has gone, and meanwhile still write into its profile.
    """
    t0 = time.monotonic()
    while (pids := _processes_naming(marker)) and time.monotonic() - t0 < timeout_s:
        if time.monotonic() - t0 > 1.0:
            for pid in pids:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.kill(pid, signal.SIGKILL)
        time.sleep(0.05)


def _remove_tree(path: Path, attempts: int = 50) -> None:
    """``shutil.rmtree(path)``, again while a helper that was just ended still adds files to it (ENOTEMPTY)."""
    for k in range(attempts):
        try:
            shutil.rmtree(path)
            return
        except FileNotFoundError:
            return
        except OSError:
            if k == attempts - 1:
                raise
            time.sleep(0.1)


def check_rrd(path) -> dict:
    """``path`` is a readable .rrd holding a recording; returns its :func:`~jawgauge.rerun_log.rrd_info`.

    Raises
    ------
    InputError
        Not a .rrd, missing, truncated, foreign, or a file holding only a blueprint.
    """
    from .rerun_log import rrd_info

    path = Path(path)
    if path.suffix != ".rrd":
        raise InputError(path, "not a .rrd file", "pass a Rerun recording ending in .rrd (a jawgauge step's rrd, or one Rerun wrote)")
    info = rrd_info(path)  # InputError for a missing, truncated or foreign file
    if not info["recordings"]:
        raise InputError(path, "the file holds no recording (only a blueprint?)", "pass the .rrd of a run, not a .rbl layout")
    return info


def screenshot(rrd, out, config: ScreenshotConfig = ScreenshotConfig(), *, blueprint=None, checked: bool = False) -> Path:
    """Render ``rrd`` with its default blueprint in Rerun's web viewer, headless, and write a PNG to ``out``.

    Starts the bundled viewer serving the web viewer on two free ports of
    127.0.0.1 (analytics off unless ``config.analytics``), opens it in headless
    Chromium with software WebGL, waits ``config.wait_s`` seconds of real time,
    and captures the page at ``config.width_px`` × ``config.height_px``. The PNG
    is written whole or not at all (temp file beside ``out``, then renamed).
    Both processes are stopped before returning.

    Parameters
    ----------
    rrd : path
        A recording written by jawgauge (or any Rerun 0.41 .rrd).
    out : path
        The PNG to write.
    config : ScreenshotConfig
        Size, wait, Chromium, analytics.
    blueprint : path, optional
        A ``.rbl`` blueprint to use instead of the one stored in ``rrd`` (same
        application id), e.g. to try a layout without re-running a pipeline.
    checked : bool
        The caller has already passed ``rrd`` through :func:`check_rrd` (it is not read twice).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    InputError
        ``rrd`` is missing or not a readable recording.
    ViewerError
        No Chromium (the message says how to install one), no websocket-client,
        or the viewer / browser did not start or answer.

    Examples
    --------
    >>> # screenshot("run.rrd", "run.png", ScreenshotConfig(wait_s=40))
    """
    rrd, out = Path(rrd), Path(out)
    if not checked:
        check_rrd(rrd)
    if out.suffix.lower() != ".png":
        raise ValueError(f"{out}: the screenshot is a PNG; give a file name ending in .png")
    chromium = find_chromium(config.chromium)
    try:
        import websocket  # noqa: F401  (websocket-client, for the DevTools protocol)
    except ImportError:
        raise ViewerError(
            "a screenshot talks to Chromium over the DevTools protocol, which needs the Python package "
            "websocket-client. Fix: pip install websocket-client (or install jawgauge with its test extra)"
        ) from None
    binary = rerun_binary()
    if not binary.exists():
        raise ViewerError(f"the Rerun viewer is missing at {binary}. Fix: reinstall rerun-sdk 0.41")
    out.parent.mkdir(parents=True, exist_ok=True)

    viewer = browser = devtools = None
    tmp = Path(tempfile.mkdtemp(prefix="jawgauge-shot-"))
    try:
        viewer_log, browser_log = tmp / "viewer.log", tmp / "chromium.log"
        try:
            viewer, grpc_port, web_port, viewer_alive = _start_viewer(rrd, blueprint, tmp, viewer_log, config)
            browser, ws_url, browser_alive = _start_browser(chromium, tmp / "chromium-profile", browser_log, config, viewer_alive)
            # A capture waits for the page's next frame, which can take long while the viewer is busy.
            devtools = _DevTools(ws_url, timeout_s=max(120.0, config.wait_s))
            devtools.call("Emulation.setDeviceMetricsOverride", width=config.width_px, height=config.height_px, deviceScaleFactor=1, mobile=False)
            proxy = f"rerun+http://{BIND_ADDRESS}:{grpc_port}/proxy"
            devtools.call("Page.navigate", url=f"http://{BIND_ADDRESS}:{web_port}/?url={urllib.parse.quote(proxy, safe='')}&persist=0")
            atomic_write_bytes(out, _capture_settled(devtools, config, browser_alive))
        except (OSError, _websocket_errors()) as exc:
            raise ViewerError(
                f"could not take the screenshot ({type(exc).__name__}: {exc}). Rerun viewer log:\n{_tail(viewer_log)}"
            ) from exc
        finally:
            if devtools is not None:
                devtools.close()
            stop_child(browser)
            stop_child(viewer)
            end_stragglers(str(tmp))  # Chromium's helpers outside its group still name its profile here
    finally:
        _remove_tree(tmp)
    return out


def _start_viewer(rrd: Path, blueprint, tmp: Path, viewer_log: Path, config: ScreenshotConfig):
    """The bundled viewer serving ``rrd`` on two free ports of 127.0.0.1 (analytics as
    configured), once its web page answers: ``(process, grpc_port, web_port, alive_check)``."""
    grpc_port, web_port = free_port(), free_port()
    while web_port == grpc_port:
        web_port = free_port()
    files = [str(rrd)] + ([str(blueprint)] if blueprint is not None else [])
    cmd = viewer_command(files[0], web=True, port=grpc_port, web_port=web_port, open_browser=False)
    cmd[2:2] = files[1:]
    env = viewer_environment(tmp / "rerun-config", analytics=config.analytics)
    env.setdefault("RUST_LOG", "info")
    with open(viewer_log, "wb") as log:
        viewer = start_child(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)

    def viewer_alive():
        if viewer.poll() is not None:
            raise ViewerError(f"the Rerun viewer exited (code {viewer.returncode}):\n{_tail(viewer_log)}")

    _wait_for("the Rerun web viewer", config.start_timeout_s, lambda: _http_ok(f"http://{BIND_ADDRESS}:{web_port}/"), viewer_alive)
    return viewer, grpc_port, web_port, viewer_alive


def _start_browser(chromium: str, profile: Path, browser_log: Path, config: ScreenshotConfig, viewer_alive):
    """Headless Chromium with a DevTools port, once it shows a page:
    ``(process, the page's DevTools websocket URL, alive_check)``."""
    with open(browser_log, "wb") as log:
        browser = start_child(chromium_command(chromium, profile, config.width_px, config.height_px),
                              stdout=subprocess.DEVNULL, stderr=log, stdin=subprocess.DEVNULL)

    def browser_alive():
        viewer_alive()
        if browser.poll() is not None:
            raise ViewerError(f"Chromium ({chromium}) exited (code {browser.returncode}):\n{_tail(browser_log)}")

    port_file = profile / "DevToolsActivePort"

    def devtools_port():
        try:
            return int(port_file.read_text().split()[0])
        except (OSError, ValueError, IndexError):
            return None

    dt_port = _wait_for("Chromium's DevTools port", config.start_timeout_s, devtools_port, browser_alive)

    def page_target():
        body = _http_ok(f"http://{BIND_ADDRESS}:{dt_port}/json/list")
        pages = [t for t in json.loads(body) if t.get("type") == "page"] if body else []
        return pages[0]["webSocketDebuggerUrl"] if pages else None

    return browser, _wait_for("Chromium's page", config.start_timeout_s, page_target, browser_alive), browser_alive
