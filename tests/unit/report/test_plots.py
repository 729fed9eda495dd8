"""Plots (kick map, sole outlines) and offscreen video: what they draw, not only that they ran."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from omnikick._optional import MissingDependencyError, require
from omnikick.errors import OmnikickError, ParameterError, SimulationError
from omnikick.kick.planner import KickRequest
from omnikick.report.plots import check_plot_path, plot_kick, plot_sweep, sole_outline
from omnikick.robot.nao import nao_h25
from omnikick.runs.episode import EpisodeResult


def _rows() -> list[dict[str, object]]:
    return [
        {"direction_deg": 90.0, "ball_distance_m": 0.8, "direction_error_deg": 4.0, "fell": False},
        {"direction_deg": -90.0, "ball_distance_m": 0.5, "direction_error_deg": 6.0, "fell": True},
        {"direction_deg": 0.0, "ball_distance_m": 1.5, "direction_error_deg": 1.0, "fell": False},
        {"direction_deg": 180.0, "error": "planner failed"},
    ]


def test_kick_map_draws_distance_and_error_by_direction(tmp_path: Path) -> None:
    path = tmp_path / "map.svg"
    figure = plot_sweep(_rows(), path)
    assert path.read_text(encoding="utf-8").lstrip().startswith("<?xml")
    assert [ax.name for ax in figure.axes] == ["polar", "polar"]
    distance_line = figure.axes[0].get_lines()[0]
    theta, radius = distance_line.get_xdata(), distance_line.get_ydata()
    # sorted by direction, closed, the failed episode left out
    np.testing.assert_allclose(theta, np.radians([-90.0, 0.0, 90.0, -90.0]))
    np.testing.assert_allclose(radius, [0.5, 1.5, 0.8, 0.5])
    np.testing.assert_allclose(figure.axes[1].get_lines()[0].get_ydata(), [6.0, 1.0, 4.0, 6.0])
    labels = [c.get_label() for c in figure.axes[0].collections]
    assert labels == ["stood", "fell"]
    assert figure.axes[0].get_theta_offset() == pytest.approx(math.pi / 2)  # 0 deg (ahead) points up


def test_sole_outlines_match_the_robot_table() -> None:
    sole = nao_h25().sole
    left = sole_outline(sole, "left", np.zeros(3))
    assert left[:, 0].max() == pytest.approx(sole.front_m) and left[:, 0].min() == pytest.approx(-sole.back_m)
    assert left[:, 1].max() == pytest.approx(sole.outer_m) and left[:, 1].min() == pytest.approx(-sole.inner_m)
    right = sole_outline(sole, "right", np.array([0.0, -0.1, 0.0]))
    # the mirror image: the inner edge (towards the left foot) is now on +y
    assert right[:, 1].max() == pytest.approx(-0.1 + sole.inner_m)
    assert right[:, 1].min() == pytest.approx(-0.1 - sole.outer_m)
    turned = sole_outline(sole, "left", np.zeros(3), yaw_rad=math.pi / 2)
    assert turned[:, 1].max() == pytest.approx(sole.front_m)  # the toes now point along +y
    np.testing.assert_allclose(left[0], left[-1])  # closed


def test_plot_rejects_unknown_format_and_missing_trace(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=r"\.png"):
        check_plot_path(tmp_path / "plot.bmp")
    result = EpisodeResult(metrics={}, plan=None, trace=None)  # type: ignore[arg-type]
    with pytest.raises(OmnikickError, match="record=True"):
        plot_kick(result, None, tmp_path / "plot.png")


def test_missing_optional_dependency_names_the_extra() -> None:
    with pytest.raises(MissingDependencyError, match=r"pip install 'omnikick\[video\]'") as info:
        require("omnikick_no_such_module", "video", "writing video")
    assert info.value.extra == "video"


def test_kick_video_gif_shows_the_robot_moving(tmp_path: Path) -> None:
    pytest.importorskip("imageio")
    from omnikick.runs.video import render_kick_video, select_gl_backend

    try:
        select_gl_backend()
    except SimulationError as error:
        pytest.skip(f"no offscreen OpenGL here: {error}")
    import imageio.v3 as iio

    path = tmp_path / "kick.gif"
    fps = 10.0
    result = render_kick_video(KickRequest(0.0), None, path, fps=fps, width=96, height=72)
    frames = iio.imread(path, index=None)
    assert frames.shape[1:3] == (72, 96)
    # the episode lasts at least the kick plus the 2 s the robot must stand after it
    assert len(frames) >= math.floor((float(result.metrics["kick_duration_s"]) + 2.0) * fps) - 1
    assert frames.mean() > 20.0, "frames are not black"
    moved = np.abs(frames[len(frames) // 3].astype(int) - frames[0].astype(int)).mean()
    assert moved > 0.5, "the robot or the ball moves between frames"


def test_kick_camera_eye_is_where_mujoco_puts_it() -> None:
    import mujoco

    from omnikick.runs.video import KickCamera
    from omnikick.sim.simulation import Simulation

    sim = Simulation()
    camera = KickCamera(azimuth_deg=KickCamera.FORWARD_AZIMUTH_DEG + 135.0)
    camera.aim(np.array([0.01, 0.02, 0.33]), np.array([-0.6, 0.4, 0.05]))
    scene = mujoco.MjvScene(sim.model, maxgeom=100)
    mujoco.mjv_updateScene(sim.model, sim.data, mujoco.MjvOption(), None, camera.camera,
                           mujoco.mjtCatBit.mjCAT_ALL, scene)
    # MuJoCo keeps two eyes half the model's inter-pupil distance either side of the camera
    np.testing.assert_allclose(camera.eye_m(), (scene.camera[0].pos + scene.camera[1].pos) / 2, atol=1e-6)


def _ball_in_view_fraction(direction_deg: float, azimuth_deg: float, aspect: float = 4 / 3) -> float:
    """Of ten views a second once the ball rolls, the share with the ball inside the frame and not hidden.

    Inside the frame: the ball's centre within the camera's vertical field of view (the model's
    ``fovy``) and the horizontal one of a frame of ``aspect``; not hidden: a ray from the camera's
    eye to the ball's centre hits the ball first.
    """
    import mujoco

    from omnikick.runs.episode import run_kick
    from omnikick.runs.video import KickCamera
    from omnikick.sim.simulation import Simulation

    camera = KickCamera(azimuth_deg=azimuth_deg)
    seen: list[bool] = []
    ticks = [0]

    def on_tick(sim: Simulation) -> None:
        ticks[0] += 1
        ball_id = sim.model.geom("ball").id
        ball = sim.data.geom_xpos[ball_id].copy()
        if ticks[0] % 10 or np.linalg.norm(ball[:2] - sim.model.body("ball").pos[:2]) < 0.05:
            return
        camera.aim(sim.truth().torso_pos_m, ball)
        eye = camera.eye_m()
        forward = np.array(camera.camera.lookat) - eye
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        ray = ball - eye
        half_v = math.radians(float(sim.model.vis.global_.fovy)) / 2
        half_h = math.atan(math.tan(half_v) * aspect)
        depth = float(ray @ forward)
        framed = depth > 0 and abs(math.atan2(ray @ right, depth)) < half_h and abs(math.atan2(ray @ up, depth)) < half_v
        hit = np.array([-1], dtype=np.int32)
        mujoco.mj_ray(sim.model, sim.data, eye, ray, None, 1, -1, hit)
        seen.append(framed and int(hit[0]) == ball_id)

    run_kick(KickRequest(direction_deg), on_tick=on_tick)
    assert len(seen) >= 10, "the ball did not roll"
    return sum(seen) / len(seen)


@pytest.mark.parametrize("direction_deg", [180.0, -135.0])
def test_the_camera_turns_with_the_kick_so_a_backward_kick_keeps_the_ball_in_view(direction_deg: float) -> None:
    from omnikick.runs.video import KickCamera

    # the camera of a forward kick, kept for a kick towards 180°, loses the ball in 1 of 22 views (measured)
    turned = _ball_in_view_fraction(direction_deg, KickCamera.FORWARD_AZIMUTH_DEG + direction_deg)
    assert turned >= 0.99, f"ball in view in {turned:.0%} of the views"
