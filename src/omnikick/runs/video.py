"""Offscreen video of a kick episode (MuJoCo's ``Renderer``; mp4 via imageio-ffmpeg, or gif).

Headless OpenGL. MuJoCo picks its OpenGL platform from the environment variable
``MUJOCO_GL`` once, when ``mujoco`` is first imported (``mujoco/__init__.py``
imports its GL-context module then). On a machine without a display the
default (GLFW) cannot make a context; ``egl`` (Mesa's EGL, ``libEGL_mesa``) or
``osmesa`` (``libOSMesa``, software) can. :func:`select_gl_backend`:

* a ``MUJOCO_GL`` set by the user is used as it is;
* otherwise each of :data:`GL_CANDIDATES` is tried in a child process (an OpenGL
  platform cannot be switched inside one process once PyOpenGL has loaded it),
  and the first that renders a frame is used: set in ``os.environ`` if mujoco is
  not imported yet, else installed as the context class of MuJoCo's classic
  renderer (``mujoco.rendering.classic.gl_context.GLContext``; there is no public
  way to switch after import).

No working backend gives a :class:`SimulationError` that says what to install.
"""

from __future__ import annotations

import importlib
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from omnikick._optional import require
from omnikick.errors import ParameterError, SimulationError
from omnikick.kick.parameters import KickParameters
from omnikick.kick.planner import KickRequest
from omnikick.report.atomic import check_folder

GL_CANDIDATES = ("egl", "osmesa")
VIDEO_FORMATS = (".mp4", ".gif")
_PROBE_TIMEOUT_S = 60.0
_BACK_OFF = 0.8  # extra camera distance per metre between torso and ball [-]
_SHADOW_CLIP = 0.3  # shadow volume of the directional light, fraction of the model extent (1 gives artifacts)
_PROBE = """
import mujoco
m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><light pos="0 0 1"/><geom size=".1"/></worldbody></mujoco>')
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
r = mujoco.Renderer(m, 8, 8)
r.update_scene(d)
r.render()
r.close()
"""
_selected: str | None = None  # the backend chosen in this process (a process-wide fact, like MUJOCO_GL itself)


def _probe(backend: str) -> str | None:
    """None if ``MUJOCO_GL=backend`` renders a frame in a child process, else the last line of its error."""
    env = {**os.environ, "MUJOCO_GL": backend}
    env.pop("PYOPENGL_PLATFORM", None)
    try:
        done = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True,
                              timeout=_PROBE_TIMEOUT_S, check=False)
    except (OSError, subprocess.TimeoutExpired) as error:
        return str(error)
    if done.returncode == 0:
        return None
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    return lines[-1] if lines else f"exit code {done.returncode}"


def select_gl_backend() -> str:
    """The OpenGL platform for offscreen rendering, made active for this process (see the module docstring)."""
    global _selected
    if _selected is not None:
        return _selected
    user = os.environ.get("MUJOCO_GL", "").strip().lower()
    if user:
        _activate(user)
        _selected = user
        return user
    failures = []
    for backend in GL_CANDIDATES:
        problem = _probe(backend)
        if problem is None:
            _activate(backend)
            _selected = backend
            return backend
        failures.append(f"MUJOCO_GL={backend}: {problem}")
    raise SimulationError("no offscreen OpenGL platform works here (" + "; ".join(failures) + "); install Mesa's "
                          "EGL (Debian: libegl1 libegl-mesa0) or OSMesa (libosmesa6), or set MUJOCO_GL")


def _activate(backend: str) -> None:
    """Make ``backend`` MuJoCo's OpenGL platform in this process."""
    if "mujoco" not in sys.modules:
        os.environ["MUJOCO_GL"] = backend
        return
    from mujoco.rendering.classic import gl_context

    if getattr(gl_context, "_MUJOCO_GL", None) == backend and getattr(gl_context, "GLContext", None) is not None:
        return  # mujoco was imported with this backend already
    if backend not in GL_CANDIDATES:
        raise SimulationError(f"MUJOCO_GL={backend} must be set before mujoco is imported; "
                              f"start a new process with it set")
    try:
        module = importlib.import_module(f"mujoco.{backend}")
    except (ImportError, RuntimeError, OSError) as error:
        raise SimulationError(f"cannot load MuJoCo's {backend} OpenGL platform: {error}") from None
    gl_context.GLContext = module.GLContext


class KickCamera:
    """A free camera that tracks the point midway between the torso and the ball.

    Its heading turns with the kick (``azimuth_deg = FORWARD_AZIMUTH_DEG + direction``), so every
    kick is seen as the forward kick is, from ahead of the ball's path and to its right: the
    ball rolls towards the camera's side of the frame instead of behind the robot (a backward kick
    seen from the front hid the ball behind the torso).

    Attributes:
        distance_m: camera distance from the tracked point while the ball is at the robot's feet [m].
        azimuth_deg: heading of the view [deg] (MuJoCo's convention).
        elevation_deg: view elevation [deg], negative looks down.

    """

    FORWARD_AZIMUTH_DEG = 150.0  # the view of a forward kick [deg]

    def __init__(self, distance_m: float = 1.3, azimuth_deg: float = FORWARD_AZIMUTH_DEG,
                 elevation_deg: float = -20.0) -> None:
        import mujoco

        self.distance_m = distance_m
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = distance_m
        self.camera.azimuth = azimuth_deg
        self.camera.elevation = elevation_deg

    def aim(self, torso_xyz: np.ndarray, ball_xyz: np.ndarray | None) -> None:
        """Look at the middle of the torso (3,) and the ball (3,) [m], backing off as the ball rolls away."""
        target = np.array(torso_xyz, dtype=float)
        separation = 0.0
        if ball_xyz is not None:
            separation = float(np.linalg.norm(target[:2] - np.asarray(ball_xyz)[:2]))
            target[:2] = 0.5 * (target[:2] + np.asarray(ball_xyz)[:2])
        target[2] = target[2] / 1.5
        self.camera.lookat[:] = target
        self.camera.distance = self.distance_m + _BACK_OFF * separation

    def eye_m(self) -> np.ndarray:
        """The camera's position (3,) [m]: ``distance`` back from ``lookat`` along the view's heading and elevation."""
        azimuth, elevation = np.radians(self.camera.azimuth), np.radians(self.camera.elevation)
        forward = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth),
                            np.sin(elevation)])
        return np.array(self.camera.lookat) - self.camera.distance * forward


def _video_writer(path: Path, fps: float) -> Any:
    """An imageio writer for ``path`` that takes (h, w, 3) uint8 frames one by one."""
    imageio = require("imageio.v2", "video", "writing video (--video)")
    if path.suffix.lower() == ".mp4":
        require("imageio_ffmpeg", "video", "writing mp4 video (--video)")
        return imageio.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264", quality=7,
                                  macro_block_size=8, ffmpeg_log_level="error")
    return imageio.get_writer(path, format="GIF", mode="I", duration=1000.0 / fps, loop=0)


def render_kick_video(request: KickRequest, params: KickParameters | None, path: str | Path, fps: float = 30.0,
                      width: int = 640, height: int = 480, **episode: Any) -> Any:
    """Run one kick episode, render it offscreen and write it to ``path`` (.mp4 or .gif).

    A frame is rendered whenever the simulation time reaches the next multiple of
    ``1/fps`` (so every k-th control tick on average, k = 1 / (fps · dt)), so the
    video plays in real time. Frames are streamed to the file, not kept.

    Args:
        request: the kick.
        params: kick parameters (package defaults if None).
        path: output file; the extension picks the format.
        fps: frame rate [1/s].
        width: frame width [pixels].
        height: frame height [pixels].
        episode: :func:`omnikick.runs.episode.run_kick`'s keywords (``seed``, ``record``, ``sim_factory``,
            ``control_dt_s``, ``servo``, ...), but not ``on_tick``.

    Returns:
        The :class:`omnikick.runs.episode.EpisodeResult` of the rendered episode.

    """
    file = Path(path)
    if file.suffix.lower() not in VIDEO_FORMATS:
        raise ParameterError(f"video file {file} must end in one of {', '.join(VIDEO_FORMATS)}", field="video")
    check_folder(file, "video file")
    if not (math.isfinite(fps) and fps > 0):
        raise ParameterError(f"fps must be a positive number, got {fps}", field="fps")
    if width < 16 or height < 16:
        raise ParameterError(f"video size {width}x{height} must be at least 16x16 pixels", field="video_size")
    require("imageio", "video", "writing video (--video)")
    select_gl_backend()
    import mujoco

    from omnikick.runs.episode import run_kick
    from omnikick.sim.simulation import Simulation

    renderer: mujoco.Renderer | None = None
    camera = KickCamera(azimuth_deg=KickCamera.FORWARD_AZIMUTH_DEG + request.direction_deg)
    period = 1.0 / fps
    state = {"next_frame_s": 0.0, "frames": 0}
    try:
        writer = _video_writer(file, fps)
    except OSError as error:
        raise SimulationError(f"cannot write video file {file}: {error}") from None

    def on_tick(sim: Simulation) -> None:
        nonlocal renderer
        if sim.time_s + 1e-9 < state["next_frame_s"]:
            return
        state["next_frame_s"] = (math.floor(sim.time_s / period + 1e-9) + 1) * period
        if renderer is None:
            sim.model.vis.global_.offwidth = max(int(sim.model.vis.global_.offwidth), width)
            sim.model.vis.global_.offheight = max(int(sim.model.vis.global_.offheight), height)
            sim.model.vis.map.shadowclip = _SHADOW_CLIP  # visual only: the physics never reads it
            try:
                renderer = mujoco.Renderer(sim.model, height, width)
            except Exception as error:  # MuJoCo raises plain Exception subclasses from the GL layer
                raise SimulationError(f"offscreen rendering failed with MUJOCO_GL={_selected}: {error}") from None
        truth = sim.truth()
        camera.aim(truth.torso_pos_m, truth.ball_pos_m)
        renderer.update_scene(sim.data, camera.camera)
        writer.append_data(renderer.render())
        state["frames"] += 1

    try:
        result = run_kick(request, params, on_tick=on_tick, **episode)
    finally:
        if renderer is not None:
            renderer.close()
        writer.close()
    return result
