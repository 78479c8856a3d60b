"""Meshcat replay of a recorded motion: live on a local server, or a standalone HTML file.

Standalone HTML: one file holding Meshcat's viewer script (read from the installed
``meshcat`` package) and the scene commands (msgpack, base64), decoded synchronously when
the page loads. It plays from ``file://`` with no network. The page reads its URL fragment:

``#t=1.25``
    pause the animation at 1.25 s (for screenshots and links to a moment);
``#robot=0``
    hide the robot (e.g. to take a background picture);
``#controls=0``
    hide the control panel.

When the scene is built the page sets ``document.title`` to ``"<title> [ready]"``.

Live: :class:`LiveReplay` starts a Meshcat server on localhost
(:func:`~.meshcat_server.start_server`: a subprocess that stops with its parent, also when
the parent is killed), loads the same scene and the animation: the browser's control panel
has play / pause / reset and a time slider, and the animation plays at real time.
:meth:`LiveReplay.stream` instead pushes the poses from Python at wall-clock rate.
"""

from __future__ import annotations

import base64
import html
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import ProblemDefinitionError
from ..kinematics.motion import Motion
from .meshcat_server import start_server
from .scene import (
    FOLLOW_ROOTS,
    Command,
    SceneOptions,
    camera_target,
    follow_shifts,
    robot_node_transforms,
    scene_commands,
)

__all__ = ["html_document", "export_html", "LiveReplay", "LiveFollow", "viewer_script"]

_PAGE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>
{viewer}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var REPLAY_COMMANDS = [
{commands}
];
function replayDecode(b64) {{
  var s = atob(b64), n = s.length, a = new Uint8Array(n);
  for (var i = 0; i < n; i++) a[i] = s.charCodeAt(i);
  return a;
}}
var REPLAY_FAILED = 0;
for (var k = 0; k < REPLAY_COMMANDS.length; k++) {{
  try {{
    viewer.handle_command_bytearray(replayDecode(REPLAY_COMMANDS[k]));
  }} catch (err) {{  // one bad command (e.g. a mesh) must not stop the scene
    REPLAY_FAILED += 1;
    console.warn("replay command " + k + " failed: " + err);
  }}
}}
REPLAY_COMMANDS = null;
var REPLAY_TARGET = {target};
if (REPLAY_TARGET !== null) {{
  // the orbit controls look at a world point (Three.js axes: y up)
  viewer.controls.target.set(REPLAY_TARGET[0], REPLAY_TARGET[2], -REPLAY_TARGET[1]);
  viewer.controls.update();
}}
function replayApplyHash() {{
  var p = new URLSearchParams(window.location.hash.slice(1));
  var a = viewer.animator;
  if (p.has("t") && a.actions.length > 0) {{
    a.play(); a.pause();
    var t = parseFloat(p.get("t"));
    a.seek(t); a.display_progress(t);
  }}
  if (p.get("robot") === "0") {{
    viewer.scene_tree.find(["robot"]).set_property("visible", false);
  }}
  if (p.get("controls") === "0") {{
    var g = document.querySelectorAll(".dg.main");
    for (var i = 0; i < g.length; i++) g[i].style.display = "none";
  }}
  viewer.set_dirty();
}}
replayApplyHash();
window.addEventListener("hashchange", replayApplyHash);
document.title = document.title + " [ready]";
</script>
</body>
</html>
"""


def viewer_script() -> str:
    """Meshcat's viewer JavaScript, from the installed package."""
    import meshcat

    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    return path.read_text(encoding="utf-8")


def _pack(cmd: Command) -> bytes:
    import umsgpack

    return umsgpack.packb(cmd)


def html_document(
    commands: list[Command], *, title: str = "robust-mpc replay", camera_target=None
) -> str:
    """A standalone HTML page running ``commands`` in Meshcat's viewer (no network).

    ``camera_target`` (3,) [m, world] is the point the orbit controls look at.
    """
    viewer = viewer_script().replace("</script", "<\\/script")
    encoded = ",\n".join('"' + base64.b64encode(_pack(c)).decode("ascii") + '"' for c in commands)
    target = (
        "null"
        if camera_target is None
        else "[" + ", ".join(f"{float(x):.6g}" for x in camera_target) + "]"
    )
    return _PAGE.format(title=html.escape(title), viewer=viewer, commands=encoded, target=target)


def export_html(
    motion: Motion,
    model,
    visual_model,
    path: str | os.PathLike,
    *,
    options: SceneOptions | None = None,
    title: str | None = None,
    naive: bool = False,
) -> Path:
    """Write the standalone HTML replay of ``motion`` to ``path``.

    Parameters
    ----------
    motion : Motion
    model, visual_model : pinocchio.Model, pinocchio.GeometryModel
        the robot the motion was recorded on (``motion.nq == model.nq``).
    path : path-like
        output file (``.html``); its folder must exist.
    options : SceneOptions
    title : str
        page title (default: ``"<robot> replay"``).
    naive : bool
        record like ``display()`` inside animation frames (for tests only; misplaces
        mirrored meshes).

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise ProblemDefinitionError(f"HTML output folder must exist (got {str(path.parent)!r})")
    cmds = scene_commands(motion, model, visual_model, options=options, naive=naive)
    path.write_text(
        html_document(
            cmds,
            title=title or f"{motion.robot} replay",
            camera_target=camera_target(motion, options),
        ),
        encoding="utf-8",
    )
    return path


class LiveReplay:
    """A Meshcat server on localhost showing a motion.

    Parameters
    ----------
    motion : Motion
    model, visual_model : pinocchio.Model, pinocchio.GeometryModel
    options : SceneOptions
    zmq_url : str, optional
        connect to a running ``meshcat-server`` instead of starting one.
    animate : bool
        load the animation (play/pause and time slider in the viewer's panel).

    Use :attr:`url` in a browser; :meth:`close` stops the server this object started (it
    also stops by itself when this process ends or is killed).
    """

    def __init__(
        self,
        motion: Motion,
        model,
        visual_model,
        *,
        options: SceneOptions | None = None,
        zmq_url: str | None = None,
        animate: bool = True,
    ) -> None:
        import io
        from contextlib import redirect_stdout

        import meshcat

        self.motion = motion
        self.model = model
        self.visual_model = visual_model
        self.options = options or SceneOptions()
        self._server: Any = None
        if zmq_url is None:
            self._server, zmq_url, _ = start_server()
        with redirect_stdout(io.StringIO()):
            self.visualizer = meshcat.Visualizer(zmq_url=zmq_url)
        self._window = self.visualizer.window
        self._sent = 0
        self._shifts: np.ndarray | None = None
        for cmd in scene_commands(
            motion, model, visual_model, options=self.options, animate=animate
        ):
            self.send(cmd)

    @property
    def url(self) -> str:
        """Address of the viewer page."""
        return str(self._window.web_url)

    def send(self, cmd: Command) -> None:
        """Send one lowered command to the server."""
        w = self._window
        w.zmq_socket.send_multipart(
            [cmd["type"].encode("utf-8"), cmd["path"].encode("utf-8"), _pack(cmd)]
        )
        w.zmq_socket.recv()
        self._sent += 1

    def show(self, t: float) -> None:
        """Pose the robot at the sample nearest to time ``t`` [s] (static transforms)."""
        from .scene import _set_transform

        k = int(np.clip(np.searchsorted(self.motion.times, t), 0, len(self.motion.times) - 1))
        for path, m in robot_node_transforms(
            self.model, self.visual_model, self.motion.q[k]
        ).items():
            self.send(_set_transform(path, m))
        if self.options.camera_follow:
            if self._shifts is None:
                self._shifts = follow_shifts(self.motion, self.options.follow_smoothing)
            shift = np.eye(4)
            shift[:3, 3] = self._shifts[k]
            for root in FOLLOW_ROOTS:
                self.send(_set_transform("/" + root, shift))

    def stream(
        self, *, rate: float = 1.0, fps: float | None = None, duration: float | None = None
    ) -> float:
        """Play the motion from Python at ``rate`` x real time; returns the wall time [s].

        Meant for a scene loaded with ``animate=False`` (a loaded animation overrides the
        streamed poses while it plays).
        """
        fps = fps or self.options.fps
        times = self.motion.times
        t_end = times[-1] if duration is None else min(times[-1], times[0] + duration)
        start = time.perf_counter()
        t = times[0]
        while t <= t_end:
            self.show(t)
            t += rate / fps
            wait = start + (t - times[0]) / rate - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
        return time.perf_counter() - start

    def scene_html(self) -> str:
        """The server's own static HTML of the current scene."""
        return self.visualizer.static_html()

    def wait(self) -> None:
        """Block until interrupted (Ctrl-C), keeping the server alive."""
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass

    def close(self) -> None:
        """Stop the server started by this object (if any)."""
        proc: Any = self._server
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except Exception:  # pragma: no cover - stubborn server
                proc.kill()

    def __enter__(self) -> LiveReplay:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LiveFollow:
    """A following camera for a live ``meshcat.Visualizer`` that is fed poses as they come
    (``robust-mpc walk --view``): :meth:`update` shifts the scene's top-level nodes by the
    start position minus the robot's low-passed horizontal position (the camera keeps its
    place, the robot stays in view), as the HTML replay does.

    Parameters
    ----------
    visualizer : meshcat.Visualizer
    roots : sequence of str
        top-level nodes to shift (e.g. ``("pinocchio", "ball", "Grid", "Axes")``).
    smoothing : float
        time constant of the low-pass [s].
    """

    def __init__(self, visualizer, roots, *, smoothing: float = 0.5) -> None:
        if not (np.isfinite(smoothing) and smoothing >= 0):
            raise ProblemDefinitionError(f"smoothing must be >= 0 s (got {smoothing!r})")
        self.visualizer = visualizer
        self.roots = tuple(roots)
        self.smoothing = float(smoothing)
        self._start: np.ndarray | None = None
        self._pos = np.zeros(2)
        self._t = 0.0

    def update(self, t: float, xy) -> np.ndarray:
        """Follow the robot at horizontal position ``xy`` [m] at time ``t`` [s]; returns the
        shift (3,) applied [m]."""
        p = np.asarray(xy, dtype=float).reshape(2)
        if self._start is None:
            self._start, self._pos = p.copy(), p.copy()
        else:
            a = 1.0 if self.smoothing == 0 else min(1.0, max(t - self._t, 0.0) / self.smoothing)
            self._pos = self._pos + a * (p - self._pos)
        self._t = float(t)
        shift = np.eye(4)
        shift[:2, 3] = self._start - self._pos
        for root in self.roots:
            self.visualizer[root].set_transform(shift)
        return shift[:3, 3].copy()
