"""The ball struck by a flat face at its centre height: it leaves, it is not wedged into the floor.

A kinematic plate (a mocap box with the robot pairs' contact settings) is driven at a
constant 1.4 m/s, the default kick's foot speed, into the ball resting on the floor of
:func:`omnikick.sim.mjcf.build_mjcf`. References, independent of the simulator:

- momentum: a ball struck by a much heavier face leaves at about (1 + e) times the face's
  speed, e = exp(−ζπ/√(1−ζ²)) the restitution of a spring-damper contact with damping ratio ζ;
- statics: while the face pushes horizontally, the floor carries the ball's weight plus the
  face's friction; with friction coefficients μ_face, μ_floor a ball in the corner of floor
  and face locks (it cannot roll or slide out) when atan μ_face + atan μ_floor ≥ 90°. It then
  takes the face's push into the floor, and the strike's force is several times what moves it.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from omnikick.sim import mjcf
from omnikick.sim.ball import BALL_MASS_KG

SPEED_MPS = 1.4
GRAVITY = 9.81


def _strike(face_friction: float | None = None) -> dict[str, float]:
    """Drive the plate through the ball; the ball's speed after, the strike's duration and its forces."""
    xml = mjcf.build_mjcf(robot=None, ball_xy=(0.0, 0.0))
    plate = ('    <body name="plate" mocap="true" pos="-0.08 0 0.05">\n'
             '      <geom name="plate" type="box" size="0.02 0.05 0.03" contype="0" conaffinity="0"/>\n'
             '    </body>\n')
    friction = "" if face_friction is None else f' friction="{face_friction} {face_friction} 0.005 0.0001 0.0001"'
    pair = (f'    <pair geom1="ball" geom2="plate" condim="3"{friction} '
            f'solref="{mjcf._f(mjcf.BALL_ROBOT_SOLREF)}"/>\n')
    xml = xml.replace("  </worldbody>", plate + "  </worldbody>").replace("  <contact>\n", "  <contact>\n" + pair)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    ball = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "ball")
    plate_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "plate")
    floor_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    dt = model.opt.timestep
    for _ in range(200):  # settle on the floor
        mujoco.mj_step(model, data)
    touching_steps, floor_peak, face_peak = 0, 0.0, 0.0
    force = np.zeros(6)
    for _ in range(int(0.1 / dt)):
        data.mocap_pos[0, 0] += SPEED_MPS * dt
        mujoco.mj_step(model, data)
        on_face = False
        for i in range(data.ncon):
            geoms = {int(data.contact[i].geom1), int(data.contact[i].geom2)}
            if plate_geom not in geoms and floor_geom not in geoms:
                continue
            mujoco.mj_contactForce(model, data, i, force)
            if plate_geom in geoms:
                on_face = True
                face_peak = max(face_peak, float(np.linalg.norm(force[:3])))
            else:
                floor_peak = max(floor_peak, float(force[0]))
        touching_steps += on_face
        if data.xpos[ball][0] > 0.2:
            break
    for _ in range(int(0.03 / dt)):  # let the plate fall behind: the ball's speed once free
        mujoco.mj_step(model, data)
    return {"ball_speed_mps": float(np.linalg.norm(data.cvel[ball][3:5])),
            "contact_s": touching_steps * dt, "floor_peak_n": floor_peak, "face_peak_n": face_peak}


def test_the_struck_ball_leaves_at_the_spring_damper_restitution() -> None:
    zeta = mjcf.BALL_ROBOT_SOLREF[1]
    restitution = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))
    out = _strike()
    # a rolling ball keeps 5/7 of a sliding start's speed; the ball leaves between the two
    assert 5.0 / 7.0 * (1.0 + restitution) * SPEED_MPS * 0.85 < out["ball_speed_mps"]
    assert out["ball_speed_mps"] < (1.0 + restitution) * SPEED_MPS * 1.1


def test_the_strike_is_soft_and_does_not_press_the_ball_into_the_floor() -> None:
    out = _strike()
    weight = BALL_MASS_KG * GRAVITY
    # a foam ball: the strike lasts several physics steps, its peak force stays a few tens of newtons
    assert out["contact_s"] >= 0.012
    assert out["face_peak_n"] < 60.0
    # the floor carries the ball's weight plus the face's friction (at most μ = 1 times a normal
    # force of the order of the ball's momentum over the strike's duration), not the face's push
    momentum_force = BALL_MASS_KG * 2.0 * SPEED_MPS / out["contact_s"]
    assert out["floor_peak_n"] < weight + 3.0 * momentum_force


def test_the_ball_floor_friction_is_below_the_wedge_lock() -> None:
    """With the face's MuJoCo default friction 1, the floor's 0.4 keeps the corner below the lock."""
    assert math.degrees(math.atan(1.0) + math.atan(mjcf.BALL_FLOOR_FRICTION)) < 90.0 - 10.0


@pytest.mark.parametrize("face_friction", [1.0, 0.5, 0.0])
def test_the_ball_leaves_at_about_the_same_speed_whatever_the_face_friction(face_friction: float) -> None:
    """Not wedged, the face's friction hardly matters: a locked ball would stay behind at μ = 1."""
    frictionless = _strike(0.0)
    out = _strike(face_friction)
    assert out["ball_speed_mps"] == pytest.approx(frictionless["ball_speed_mps"], rel=0.15)
