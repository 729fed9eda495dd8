"""The servo model against its equations, the data sheet, and MuJoCo's DC motor as simulated.

The independent reference is a DC motor written at the motor shaft from the data
sheet's two figures (stall torque τs and no-load speed ω0 at a drive voltage V):
K = V/ω0, R = K·V/τs, current i = (V − K·ω_motor)/R, torque at the joint
η·N·K·i with ω_motor = N·ω_joint — the textbook circuit, not the joint-level line the
module writes, and not MuJoCo's ``nominal`` shortcut.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from omnikick.errors import ParameterError
from omnikick.interface import JointCommand
from omnikick.robot.nao import COUPLED_JOINTS, JOINT_NAMES, nao_h25
from omnikick.robot.servos import DRIVES, MOTORS, SERVO_PROFILES, SERVOS, servo_profile
from omnikick.sim.simulation import Simulation

ROBOT = nao_h25()
HIP_ROLL = ROBOT.joints[JOINT_NAMES.index("LHipRoll")]
KNEE = ROBOT.joints[JOINT_NAMES.index("LKneePitch")]


def _motor_shaft_torque(joint_name: str, eta: float, omega_joint: float, volts: float = 12.0) -> float:
    """The textbook DC motor at the shaft, through the gear, at full drive voltage ``volts``."""
    motor, n = MOTORS[DRIVES[joint_name[1:]][0]], DRIVES[joint_name[1:]][1]
    k = volts / motor.no_load_speed_radps
    r = k * volts / motor.stall_torque_nm
    current = (volts - k * n * omega_joint) / r
    return eta * n * k * current


def _torque_now(sim: Simulation, joint: str, speed: float, target_offset: float, stiffness: float = 1.0) -> float:
    """The actuator's torque with the joint moving at ``speed`` and its target ``target_offset`` away (rad)."""
    q = sim.truth().joint_positions_rad.copy()
    sim.apply(JointCommand(q, np.full(len(q), stiffness), "test"))  # the stiffness: the motors' current limits
    # the set-points straight into MuJoCo's controls (no slew towards them), for a static reading
    sim.data.ctrl[:] = [q[JOINT_NAMES.index(n)] for n in sim.actuator_names]
    sim.data.ctrl[sim.actuator_names.index(joint)] += target_offset
    sim.data.qvel[:] = 0.0
    sim.data.qvel[sim.model.jnt_dofadr[sim.model.joint(joint).id]] = speed
    mujoco.mj_forward(sim.model, sim.data)
    return float(sim.actuator_torques()[sim.actuator_names.index(joint)])


@pytest.fixture(scope="module")
def datasheet() -> Simulation:
    return Simulation(ball_xy=None, servo="datasheet")


def test_torque_speed_line_against_the_motor_equations(datasheet: Simulation) -> None:
    """Stall torque at rest, half of it at half the no-load speed, none at no-load speed: the DC motor's line."""
    eta = SERVOS["datasheet"].gear_efficiency
    servo = SERVOS["datasheet"].joint(HIP_ROLL)
    omega0 = servo.no_load_speed_radps
    assert omega0 == pytest.approx(8000 * 2 * math.pi / 60 / 201.3)  # the data sheet's no-load speed / N
    assert servo.stall_torque_nm == pytest.approx(eta * 201.3 * 0.0595)
    for fraction in (0.0, 0.5, 1.0):
        reference = _motor_shaft_torque("LHipRoll", eta, fraction * omega0)
        assert reference == pytest.approx(servo.stall_torque_nm * (1.0 - fraction), abs=1e-9)
        simulated = _torque_now(datasheet, "LHipRoll", fraction * omega0, target_offset=0.5)  # the loop saturates
        assert simulated == pytest.approx(reference, rel=1e-6, abs=1e-6)


def test_braking_is_capped_by_the_current_limit(datasheet: Simulation) -> None:
    """Against the motion the back-EMF adds to the drive: the torque would exceed stall, the current limit caps it."""
    stall = SERVOS["datasheet"].joint(KNEE).stall_torque_nm
    omega0 = SERVOS["datasheet"].joint(KNEE).no_load_speed_radps
    uncapped = -_motor_shaft_torque("LKneePitch", SERVOS["datasheet"].gear_efficiency, -0.5 * omega0)
    assert uncapped == pytest.approx(-1.5 * stall)  # what the motor alone would give at −V
    assert _torque_now(datasheet, "LKneePitch", 0.5 * omega0, target_offset=-0.5) == pytest.approx(-stall, rel=1e-6)
    # moving at twice the no-load speed, still braking with the full current
    assert _torque_now(datasheet, "LKneePitch", 2.0 * omega0, target_offset=-0.5) == pytest.approx(-stall, rel=1e-6)
    # driven with the motion beyond no-load speed, the motor brakes by itself (generator)
    assert _torque_now(datasheet, "LKneePitch", 1.5 * omega0, target_offset=0.5) == pytest.approx(
        -0.5 * stall, rel=1e-6)


def test_stiffness_limits_the_current(datasheet: Simulation) -> None:
    """Stiffness 0.4: 40 % of the stall torque at rest, and the braking cap at 40 % too."""
    stall = SERVOS["datasheet"].joint(KNEE).stall_torque_nm
    omega0 = SERVOS["datasheet"].joint(KNEE).no_load_speed_radps
    assert _torque_now(datasheet, "LKneePitch", 0.0, 0.5, stiffness=0.4) == pytest.approx(0.4 * stall, rel=1e-6)
    assert _torque_now(datasheet, "LKneePitch", 0.5 * omega0, -0.5, stiffness=0.4) == pytest.approx(-0.4 * stall,
                                                                                                   rel=1e-6)
    # below the limit the position loop decides: kp · error, unchanged by stiffness
    kp = SERVOS["datasheet"].joint(KNEE).kp
    assert _torque_now(datasheet, "LKneePitch", 0.0, 0.01, stiffness=0.4) == pytest.approx(kp * 0.01, rel=1e-6)


def test_one_hip_yaw_pitch_motor(datasheet: Simulation) -> None:
    """25 motors for 26 joints: RHipYawPitch has no actuator, no rotor inertia and no friction of its own."""
    m = datasheet.model
    assert m.nu == 25 and "RHipYawPitch" not in datasheet.actuator_names
    right, left = (m.jnt_dofadr[m.joint(n).id] for n in ("RHipYawPitch", "LHipYawPitch"))
    assert m.dof_armature[right] == 0.0 and m.dof_damping[right] == 0.0 and m.dof_frictionloss[right] == 0.0
    expected = SERVOS["datasheet"].joint(ROBOT.joints[JOINT_NAMES.index("LHipYawPitch")])
    assert expected.armature > 0.0 and m.dof_armature[left] == pytest.approx(expected.armature)
    assert expected.frictionloss > 0.0 and m.dof_frictionloss[left] == pytest.approx(expected.frictionloss)
    assert list(COUPLED_JOINTS) == ["RHipYawPitch"]


def test_armature_is_the_rotor_through_the_gear() -> None:
    """Armature = J_rotor · N², per joint, from the profile's end of the rotor-inertia range."""
    for name, end in (("datasheet", 1), ("soft", 2), ("stiff", 0)):
        servo = SERVOS[name].joint(KNEE)
        assert servo.armature == pytest.approx(MOTORS["1"].rotor_inertia_kgm2[end] * 130.85**2)


def test_profiles_span_the_credible_range() -> None:
    """Soft < datasheet < stiff in torque and gain; legacy is the old servo (stall × N, no gear losses)."""
    torques = [SERVOS[n].joint(HIP_ROLL).stall_torque_nm for n in ("soft", "datasheet", "stiff")]
    gains = [SERVOS[n].joint(HIP_ROLL).kp for n in ("soft", "datasheet", "stiff")]
    assert torques == sorted(torques) and gains == sorted(gains)
    legacy = SERVOS["legacy"].joint(HIP_ROLL)
    assert legacy.stall_torque_nm == pytest.approx(0.0595 * 201.3) and legacy.kp == pytest.approx(
        0.0595 * 201.3 / 0.1)
    hulks = SERVOS["hulks"].joint(KNEE)
    assert (hulks.kp, hulks.stall_torque_nm, hulks.armature) == (21.1, 5.0, 0.045)
    assert SERVOS["webots"].joint(HIP_ROLL).stall_torque_nm == 14.8
    assert SERVOS["simrobot"].joint(KNEE).no_load_speed_radps == pytest.approx(math.radians(500.0))
    assert set(SERVO_PROFILES) == {"datasheet", "soft", "stiff", "webots", "simrobot", "hulks", "legacy"}


@pytest.mark.parametrize("name", SERVO_PROFILES)
def test_every_profile_stands(name: str) -> None:
    """Two seconds of standing on each profile: the robot stays up and still."""
    from omnikick.sim.simulation import run_stand

    result = run_stand(2.0, servo=name)
    assert not result.fell and result.torso_height_m > 0.28


def test_servo_file(tmp_path: object) -> None:
    """A servo file with every constant loads; a missing or negative one is an error naming the valid profiles."""
    from pathlib import Path

    folder = Path(str(tmp_path))
    values = {"kind": "dcmotor", "source": "", "gear_efficiency": 0.6, "full_current_error_rad": 0.15,
              "loop_damping_ratio": 0.8, "rotor_inertia_end": 1, "coulomb_fraction": 0.02, "viscous_fraction": 0.01}
    good = folder / "bench.json"
    good.write_text(json.dumps(values))
    profile = servo_profile(str(good))
    assert profile.name == "bench" and profile.gear_efficiency == 0.6
    missing = folder / "missing.json"
    missing.write_text(json.dumps({k: v for k, v in values.items() if k != "gear_efficiency"}))
    with pytest.raises(ParameterError, match="missing gear_efficiency.*valid: datasheet"):
        servo_profile(str(missing))
    negative = folder / "negative.json"
    negative.write_text(json.dumps({**values, "coulomb_fraction": -0.1}))
    with pytest.raises(ParameterError, match="coulomb_fraction must be a finite number >= 0"):
        servo_profile(str(negative))
    with pytest.raises(ParameterError, match="unknown servo 'nao'; valid: datasheet, soft, stiff"):
        servo_profile("nao")


@pytest.mark.parametrize(("change", "message"), [
    ({"gear_efficiency": 5.0}, "gear_efficiency must be in \\(0, 1\\], got 5.0"),
    ({"full_current_error_rad": 0.0}, "full_current_error_rad must be > 0 for a dcmotor, got 0.0"),
    ({"rotor_inertia_end": 1.0}, "rotor_inertia_end must be 0, 1 or 2, got 1.0"),
    ({"rotor_inertia_end": True}, "rotor_inertia_end must be 0, 1 or 2, got True"),
    ({"kind": "stepper"}, "kind must be dcmotor or position, got 'stepper'"),
    ({"source": 5}, "source must be a string, got 5"),
    ({"kind": "position", "source": "gazebo"}, "a position servo's source must be one of"),
])
def test_every_bad_servo_file_names_the_field_and_the_valid_profiles(tmp_path: object, change: dict[str, object],
                                                                      message: str) -> None:
    from pathlib import Path

    values = {"kind": "dcmotor", "source": "", "gear_efficiency": 0.6, "full_current_error_rad": 0.15,
              "loop_damping_ratio": 0.8, "rotor_inertia_end": 1, "coulomb_fraction": 0.02, "viscous_fraction": 0.01}
    bad = Path(str(tmp_path)) / "bad.json"
    bad.write_text(json.dumps({**values, **change}))
    with pytest.raises(ParameterError, match=message + ".*; valid: datasheet, soft, stiff"):
        servo_profile(str(bad))


def test_cli_rejects_an_unknown_servo() -> None:
    """`omnikick kick --servo nao`: one error line listing the profiles, exit 2, nothing run."""
    out = subprocess.run([sys.executable, "-m", "omnikick.cli", "kick", "--direction", "0", "--servo", "nao"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("omnikick: error:") and "datasheet, soft, stiff" in lines[0]
