"""The suite's end check: no test leaves a process or a listening port behind; Ctrl-C as a terminal has it.

Tests start real children (the Rerun viewer, Chromium, Dask clusters, the
jawgauge command itself). At the end of the session every child of this test
process must have ended and this process must listen on no TCP port; what is
left is named (pid, command line, ports), then ended, and the session fails.
Python's own helpers that end with the interpreter are allowed: the
multiprocessing resource tracker and fork server.
"""

from __future__ import annotations

import signal
import time

import pytest


def pytest_configure(config):
    """Children start with Ctrl-C as a terminal's foreground job has it.

    A suite started in the background of a script (``cmd &``) inherits SIGINT ignored, and a
    Python child keeps it ignored, so the tests that press Ctrl-C on a child (tests/test_faults.py)
    would test the launcher, not the command. A handler set here makes every exec'd child start
    with SIGINT at its default.
    """
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)

#: children that Python itself keeps for the interpreter's lifetime and ends at exit
_INTERPRETER_HELPERS = ("multiprocessing.resource_tracker", "multiprocessing.forkserver")
#: how long a child that is already stopping may take to go
_GRACE_S = 15.0


def _leftovers(psutil, me):
    """This process's live children (not the interpreter's helpers), and the TCP ports it and they listen on."""
    children = []
    for child in me.children(recursive=True):
        try:
            if child.status() == psutil.STATUS_ZOMBIE:
                continue
            cmdline = " ".join(child.cmdline())
        except psutil.NoSuchProcess:
            continue
        if not any(helper in cmdline for helper in _INTERPRETER_HELPERS):
            children.append((child, cmdline))
    ports = []
    for proc in [me] + [c for c, _ in children]:
        try:
            connections = proc.net_connections(kind="tcp")
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        ports += [(proc.pid, c.laddr.port) for c in connections if c.status == psutil.CONN_LISTEN]
    return children, ports


@pytest.fixture(scope="session", autouse=True)
def no_process_or_port_left_behind():
    psutil = pytest.importorskip("psutil")
    me = psutil.Process()
    yield
    deadline = time.monotonic() + _GRACE_S
    children, ports = _leftovers(psutil, me)
    while (children or ports) and time.monotonic() < deadline:
        time.sleep(0.5)
        children, ports = _leftovers(psutil, me)
    if not (children or ports):
        return
    for child, _ in children:
        try:
            child.kill()
        except psutil.NoSuchProcess:
            pass
    named = [f"pid {c.pid}: {cmd[:200]}" for c, cmd in children] + [f"pid {pid} listens on 127.0.0.1:{port}" for pid, port in ports]
    pytest.fail("the tests left behind " + "; ".join(named), pytrace=False)
