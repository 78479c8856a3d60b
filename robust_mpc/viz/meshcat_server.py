"""A ``meshcat-server`` that stops with the process that started it.

:func:`start_server` runs this module as a subprocess (``python -m
robust_mpc.viz.meshcat_server PARENT_PID``): the child watches its parent and exits as soon
as the parent is gone, also when the parent is killed (no orphan server holding the
ports). On Linux the child also asks the kernel for a SIGTERM when its parent dies
(``PR_SET_PDEATHSIG``); everywhere it polls the parent every 0.2 s.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from typing import Any

__all__ = ["start_server", "live_visualizer"]


def _parent_alive(pid: int) -> bool:
    if os.getppid() != pid:  # re-parented: the parent has exited
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - alive, owned by another user
        return True
    return True


def _watch(pid: int) -> None:
    while _parent_alive(pid):
        time.sleep(0.2)
    os._exit(0)


def _death_signal() -> None:
    """Linux: SIGTERM to this process when its parent dies."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # pragma: no cover - no prctl
        pass


def _serve(parent: int) -> None:  # pragma: no cover - runs in the subprocess
    _death_signal()
    if not _parent_alive(parent):
        return
    threading.Thread(target=_watch, args=(parent,), daemon=True).start()
    from meshcat.servers import zmqserver

    sys.argv = [sys.argv[0]]
    zmqserver.main()


def start_server(*, timeout: float = 20.0) -> tuple[Any, str, str]:
    """Start a Meshcat server tied to this process.

    Returns
    -------
    (subprocess.Popen, zmq_url, web_url)

    Raises
    ------
    RuntimeError
        the server did not start within ``timeout`` [s].
    """
    args = [sys.executable, "-u", "-m", "robust_mpc.viz.meshcat_server", str(os.getpid())]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    urls: dict[str, str] = {}
    deadline = time.monotonic() + timeout
    assert proc.stdout is not None
    while len(urls) < 2:
        line = proc.stdout.readline().decode("utf-8", "replace").strip()
        m = re.match(r"(zmq_url|web_url)=(\S+)", line)
        if m:
            urls[m.group(1)] = m.group(2)
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            err = proc.stderr.read().decode("utf-8", "replace") if proc.stderr else ""
            raise RuntimeError(f"the Meshcat server did not start: {err.strip()[-300:]}")
    for stream in (proc.stdout, proc.stderr):  # drain the pipes: a full pipe blocks it
        threading.Thread(target=_drain, args=(stream,), daemon=True).start()
    return proc, urls["zmq_url"], urls["web_url"]


def _drain(stream) -> None:
    for _ in iter(stream.readline, b""):
        pass


def live_visualizer():
    """A ``meshcat.Visualizer`` on a server started by :func:`start_server` (stopped at
    exit, and when this process is killed). Its server process is
    ``vis.window.server_proc``."""
    import atexit
    import io
    from contextlib import redirect_stdout

    import meshcat

    proc, zmq_url, _ = start_server()
    atexit.register(_stop, proc)
    with redirect_stdout(io.StringIO()):
        vis = meshcat.Visualizer(zmq_url=zmq_url)
    vis.window.server_proc = proc
    return vis


def _stop(proc) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:  # pragma: no cover - stubborn server
            proc.kill()


if __name__ == "__main__":  # pragma: no cover - the subprocess
    _serve(int(sys.argv[1]))
