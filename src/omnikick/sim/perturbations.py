"""Perturbations of the simulated world: sensor noise, latency, model error, ball placement, pushes.

:class:`Perturbations` names every perturbation with its default level — the
*default perturbation level* that ``omnikick stress --level 1`` runs at;
:meth:`Perturbations.scaled` multiplies all levels (``scaled(2.0)`` is "twice the
defaults") and :meth:`Perturbations.none` switches them off.

:class:`PerturbedSimulation` is a :class:`~omnikick.sim.simulation.Simulation`
that applies them. Where each one acts:

* sensor noise, bias and quantization act on the *outputs* of
  :meth:`~PerturbedSimulation.read_sensors`, never on the physics, so
  :meth:`~omnikick.sim.simulation.Simulation.truth` is untouched and the
  controller only ever sees the corrupted readings;
* latency: :meth:`~PerturbedSimulation.read_sensors` returns the (noisy) reading
  taken ``latency_cycles`` control cycles earlier;
* model error changes this simulator's MuJoCo model copy only (``body_mass`` and
  ``body_inertia``, ``body_ipos``, the position servos' ``kp``/``kv``); the
  :class:`~omnikick.robot.nao.RobotModel` table the controller plans with is not
  touched;
* ball placement noise moves the simulated ball away from where the planner
  believes it is;
* a :class:`Push` is a horizontal force on the torso (at its centre of mass,
  ``data.xfrc_applied``) held constant for a whole number of control cycles so
  that its time integral is exactly the requested impulse.

Determinism: every random draw comes from generators seeded with
``(seed, stream)``; the model error and the biases are drawn once per simulator,
the per-reading noise stream restarts at every :meth:`~PerturbedSimulation.reset`.
Draws are standard normal or uniform on [−1, 1] and multiplied by the level, so
for one seed ``scaled(2.0)`` gives exactly twice the perturbation of the defaults.

Frames: push directions are headings in the ground frame (0° = +x forward,
+90° = +y left); sensor quantities are in the frames of
:class:`~omnikick.interface.SensorReadings`.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import mujoco
import numpy as np

from omnikick.errors import ParameterError
from omnikick.interface import JointCommand, SensorReadings
from omnikick.kick.phases import Phase
from omnikick.robot.nao import RobotModel
from omnikick.robot.servos import DEFAULT_SERVO, ServoProfile
from omnikick.sim.simulation import Simulation

#: Resolution of the NAO's 12-bit magnetic rotary encoders [rad].
NAO_ENCODER_RESOLUTION_RAD = 2.0 * math.pi / 4096
_STREAM_MODEL, _STREAM_SENSOR_BIAS, _STREAM_SENSOR_NOISE, _STREAM_BALL = 1, 2, 3, 4
BALL_CLEAR_TRIES = 8  # times a ball placement error that puts the ball into the robot is halved
_PHASE_NAMES = frozenset(p.value for p in Phase) - {Phase.IDLE.value, Phase.DONE.value, Phase.RECOVER.value}


def _check_non_negative(owner: str, name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
        raise ParameterError(f"{owner}.{name} must be a finite number >= 0, got {value!r}", field=name)


@dataclass(frozen=True)
class Push:
    """An external push: a horizontal impulse on the torso, at a kick phase or a time.

    Attributes:
        impulse_n_s: magnitude of the impulse ∫F dt [N·s], ≥ 0.
        direction_deg: heading of the force in the ground frame [deg]: 0 forward (+x), 90 left (+y).
        phase: name of a kick phase (``"lift"``, ``"retract"``, ``"kick"``, …, see
            :class:`~omnikick.kick.phases.Phase`); the push starts ``delay_s`` after the first
            command of that phase reaches the simulator. None: ``delay_s`` counts from the reset.
        delay_s: delay from the phase start (or the reset) to the push [s], ≥ 0.
        duration_s: length of the push window [s], rounded to whole control cycles (at least one);
            the force is ``impulse_n_s`` divided by the rounded window.

    """

    impulse_n_s: float
    direction_deg: float = 0.0
    phase: str | None = Phase.KICK.value
    delay_s: float = 0.0
    duration_s: float = 0.05

    def __post_init__(self) -> None:
        _check_non_negative("Push", "impulse_n_s", self.impulse_n_s)
        _check_non_negative("Push", "delay_s", self.delay_s)
        if not (isinstance(self.direction_deg, int | float) and math.isfinite(self.direction_deg)):
            raise ParameterError(f"Push.direction_deg must be a finite number of degrees, got {self.direction_deg!r}",
                                 field="direction_deg")
        if not (isinstance(self.duration_s, int | float) and math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ParameterError(f"Push.duration_s must be > 0 s, got {self.duration_s!r}", field="duration_s")
        if self.phase is not None and self.phase not in _PHASE_NAMES:
            raise ParameterError(f"Push.phase {self.phase!r} is not a kick phase; valid: "
                                 f"{', '.join(sorted(_PHASE_NAMES))} or None", field="phase")

    def cycles(self, control_dt_s: float) -> int:
        """The whole control cycles the push lasts at ``control_dt_s`` [s]: ``duration_s`` rounded, at least one."""
        return max(1, int(round(self.duration_s / control_dt_s)))

    @property
    def unit_vector(self) -> np.ndarray:
        """Direction of the force in the ground frame, shape (3,)."""
        a = math.radians(self.direction_deg)
        return np.array([math.cos(a), math.sin(a), 0.0])


@dataclass(frozen=True)
class Perturbations:
    """Every perturbation of the simulated world, each at its default level.

    Noise is zero-mean Gaussian with the given standard deviation, drawn anew for
    every reading; a bias is drawn once per simulator (per sensor axis, Gaussian
    with the given standard deviation) and then stays constant. Model errors are
    drawn once per simulator, uniformly in ± the given bound, per body or servo.

    Attributes:
        fsr_noise_std_n: FSR noise [N] per sensor and reading (the NAO's FSRs read 0–25 N).
        fsr_bias_std_n: FSR offset [N] per sensor.
        encoder_resolution_rad: joint angles are rounded to multiples of this [rad]
            (default: the NAO's 12-bit magnetic encoders, 2π/4096); 0 = no quantization.
        gyro_noise_std_radps, gyro_bias_std_radps: gyrometer noise and bias [rad/s] per axis.
        accel_noise_std_mps2, accel_bias_std_mps2: accelerometer noise and bias [m/s²] per axis.
        tilt_noise_std_rad: noise of the inertial unit's torso roll and pitch [rad].
        latency_cycles: the readings the controller gets are this many control cycles old.
        link_mass_error: relative error of every link's mass (and inertia) [-]: ±5 %.
        com_offset_error_m: error of every link's CoM position per axis [m]: ±5 mm.
        servo_gain_error: relative error of every servo's gains kp, kv [-]: ±10 %.
        ball_placement_std_m: the simulated ball lies this far (std per axis) from where
            it was asked to be [m].
        push: an external push, or None (the default level has none).

    """

    fsr_noise_std_n: float = 0.3
    fsr_bias_std_n: float = 0.3
    encoder_resolution_rad: float = NAO_ENCODER_RESOLUTION_RAD
    gyro_noise_std_radps: float = 0.01
    gyro_bias_std_radps: float = 0.005
    accel_noise_std_mps2: float = 0.05
    accel_bias_std_mps2: float = 0.05
    tilt_noise_std_rad: float = 0.002
    latency_cycles: int = 1
    link_mass_error: float = 0.05
    com_offset_error_m: float = 0.005
    servo_gain_error: float = 0.10
    ball_placement_std_m: float = 0.01
    push: Push | None = field(default=None)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if f.name not in ("push", "latency_cycles"):
                _check_non_negative("Perturbations", f.name, getattr(self, f.name))
        if not isinstance(self.latency_cycles, int) or isinstance(self.latency_cycles, bool) \
                or self.latency_cycles < 0:
            raise ParameterError(f"Perturbations.latency_cycles must be an integer >= 0, got {self.latency_cycles!r}",
                                 field="latency_cycles")
        for name in ("link_mass_error", "servo_gain_error"):
            if getattr(self, name) >= 1.0:
                raise ParameterError(f"Perturbations.{name} must lie in [0, 1), got {getattr(self, name)!r}",
                                     field=name)

    @classmethod
    def none(cls) -> Perturbations:
        """No perturbation at all: a :class:`PerturbedSimulation` then behaves like a plain Simulation."""
        return cls().scaled(0.0)

    def scaled(self, factor: float) -> Perturbations:
        """All levels times ``factor`` (latency rounded to whole cycles); the push is kept as it is."""
        _check_non_negative("Perturbations.scaled", "factor", factor)
        changes: dict[str, object] = {}
        for f in dataclasses.fields(self):
            if f.name == "push":
                continue
            if f.name == "latency_cycles":
                changes[f.name] = int(round(self.latency_cycles * factor))
            else:
                changes[f.name] = getattr(self, f.name) * factor
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    def with_push(self, push: Push | None) -> Perturbations:
        """These perturbations with ``push`` instead of the current one."""
        return dataclasses.replace(self, push=push)


def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([seed, stream])


class PerturbedSimulation(Simulation):
    """A :class:`Simulation` with :class:`Perturbations` applied, deterministically from ``seed``.

    Same arguments as :class:`Simulation`, plus ``perturbations`` (the defaults if None).
    ``seed`` must be ≥ 0. The drawn model error is kept for inspection:
    ``mass_factors`` and ``com_offsets_m`` per MuJoCo body (1 and 0 for the world and
    the ball), ``gain_factors`` per actuator; ``ball_offset_m`` is the ball's
    placement error (2,) [m]; ``push_started_s`` is when the push began (None before).
    """

    def __init__(self, robot: RobotModel | None = None, physics_dt_s: float = 0.002, control_dt_s: float = 0.01,
                 ball_xy: tuple[float, float] | None = (0.15, 0.05), seed: int = 0,
                 perturbations: Perturbations | None = None, servo: str | ServoProfile = DEFAULT_SERVO) -> None:
        if not isinstance(seed, int) or seed < 0:
            raise ParameterError(f"simulator seed must be an integer >= 0, got {seed!r}", field="seed")
        self.perturbations = p = perturbations if perturbations is not None else Perturbations()
        self.ball_offset_m = np.zeros(2)
        self._ball_planned = ball_xy
        if ball_xy is not None:
            self.ball_offset_m = p.ball_placement_std_m * _rng(seed, _STREAM_BALL).standard_normal(2)
            ball_xy = (float(ball_xy[0] + self.ball_offset_m[0]), float(ball_xy[1] + self.ball_offset_m[1]))
        self._history: deque[SensorReadings] = deque(maxlen=p.latency_cycles + 1)
        self._noise = _rng(seed, _STREAM_SENSOR_NOISE)
        self._push_force = np.zeros(3)
        self._push_cycles_left = 0
        self._push_start_s: float | None = None
        self.push_started_s: float | None = None
        self._ready = False  # Simulation.__init__ calls reset() before the model error is applied
        super().__init__(robot, physics_dt_s=physics_dt_s, control_dt_s=control_dt_s, ball_xy=ball_xy, seed=seed,
                         servo=servo)
        bias = _rng(seed, _STREAM_SENSOR_BIAS)
        self._fsr_bias = {side: p.fsr_bias_std_n * bias.standard_normal(4) for side in ("left", "right")}
        self._gyro_bias = p.gyro_bias_std_radps * bias.standard_normal(3)
        self._accel_bias = p.accel_bias_std_mps2 * bias.standard_normal(3)
        self._apply_model_error(_rng(seed, _STREAM_MODEL))
        self._ready = True
        self.reset()

    def _ball_in_robot(self) -> bool:
        """The ball penetrates a geom of the robot (after :meth:`Simulation.reset`'s ``mj_forward``)."""
        m, d = self.model, self.data
        ball = self._ball_geom
        for i in range(d.ncon):
            c = d.contact[i]
            other = c.geom2 if c.geom1 == ball else c.geom1 if c.geom2 == ball else -1
            if other >= 0 and m.geom_bodyid[other] != 0 and c.dist < 0.0:  # body 0: the world (the floor)
                return True
        return False

    # -- model error ----------------------------------------------------------------------------
    def _apply_model_error(self, rng: np.random.Generator) -> None:
        """Scale masses/inertias, shift CoMs and scale servo gains of this simulator's model copy."""
        m, p = self.model, self.perturbations
        robot_bodies = np.nonzero(m.body_rootid == self._torso)[0]
        self.mass_factors = np.ones(m.nbody)
        self.com_offsets_m = np.zeros((m.nbody, 3))
        self.mass_factors[robot_bodies] = 1.0 + p.link_mass_error * rng.uniform(-1.0, 1.0, len(robot_bodies))
        self.com_offsets_m[robot_bodies] = p.com_offset_error_m * rng.uniform(-1.0, 1.0, (len(robot_bodies), 3))
        self.gain_factors = 1.0 + p.servo_gain_error * rng.uniform(-1.0, 1.0, m.nu)
        m.body_mass[:] *= self.mass_factors
        m.body_inertia[:] *= self.mass_factors[:, None]
        m.body_ipos[:] += self.com_offsets_m
        position = m.actuator_gaintype != mujoco.mjtGain.mjGAIN_DCMOTOR
        f_pos, f_dc = self.gain_factors[position], self.gain_factors[~position]
        m.actuator_gainprm[position, 0] *= f_pos  # position servo: force = kp (ctrl − q) − kv q̇
        m.actuator_biasprm[position, 1] *= f_pos
        m.actuator_biasprm[position, 2] *= f_pos
        m.actuator_gainprm[~position, 4] *= f_dc  # DC motor: its position loop's kp and kd
        m.actuator_gainprm[~position, 6] *= f_dc
        mujoco.mj_setConst(m, self.data)  # subtree masses and the other constants derived from the masses

    # -- episode ----------------------------------------------------------------------------------
    def reset(self, q_stand: np.ndarray | None = None) -> None:
        """:meth:`Simulation.reset`, then restart the noise stream, the latency buffer and the push.

        A ball placement error that would put the ball into the standing robot (MuJoCo
        would then shoot it out) is halved until the ball is clear of it; ``ball_offset_m``
        is the offset used.
        """
        super().reset(q_stand)
        for _ in range(BALL_CLEAR_TRIES):
            if self._ball_planned is None or not np.any(self.ball_offset_m) or not self._ball_in_robot():
                break  # no ball, no offset to shorten, or clear of the robot
            self.ball_offset_m = 0.5 * self.ball_offset_m
            self.ball_xy = (float(self._ball_planned[0] + self.ball_offset_m[0]),
                            float(self._ball_planned[1] + self.ball_offset_m[1]))
            super().reset(q_stand)
        if not self._ready:
            return
        self._noise = _rng(self.seed, _STREAM_SENSOR_NOISE)
        self._push_force[:] = 0.0
        self.data.xfrc_applied[:] = 0.0
        self._push_cycles_left = 0
        self._push_start_s = None
        self.push_started_s = None
        push = self.perturbations.push
        if push is not None and push.phase is None:
            self._push_start_s = self.time_s + push.delay_s
        self._history.clear()
        if self.perturbations.latency_cycles > 0:
            reading = self._measure()
            for _ in range(self.perturbations.latency_cycles + 1):
                self._history.append(reading)  # before the first step the robot stood still

    def apply(self, command: JointCommand) -> None:
        """:meth:`Simulation.apply`; the first command of the push's phase schedules the push."""
        super().apply(command)
        push = self.perturbations.push
        if push is not None and push.phase is not None and self._push_start_s is None \
                and command.phase == push.phase:
            self._push_start_s = self.time_s + push.delay_s

    def step(self) -> None:
        """:meth:`Simulation.step` with the push force on the torso while its window lasts."""
        push = self.perturbations.push
        if push is not None and self._push_start_s is not None and self.push_started_s is None \
                and self.time_s >= self._push_start_s - 1e-9:
            cycles = push.cycles(self.control_dt_s)
            self._push_force = push.unit_vector * (push.impulse_n_s / (cycles * self.control_dt_s))
            self._push_cycles_left = cycles
            self.push_started_s = self.time_s
        if self._push_cycles_left > 0:
            self.data.xfrc_applied[self._torso, :3] = self._push_force
        super().step()
        if self._push_cycles_left > 0:
            self._push_cycles_left -= 1
            if self._push_cycles_left == 0:
                self.data.xfrc_applied[self._torso, :3] = 0.0
        if self.perturbations.latency_cycles > 0:
            self._history.append(self._measure())

    # -- sensors ------------------------------------------------------------------------------
    def read_sensors(self) -> SensorReadings:
        """The reading of ``latency_cycles`` control cycles ago, with noise, bias and quantization."""
        if self.perturbations.latency_cycles > 0:
            return self._history[0]
        return self._measure()

    def _measure(self) -> SensorReadings:
        """The current reading of :meth:`Simulation.read_sensors`, corrupted (draws from the noise stream)."""
        clean = super().read_sensors()
        p, rng = self.perturbations, self._noise
        q = clean.joint_positions_rad
        if p.encoder_resolution_rad > 0.0:
            q = np.round(q / p.encoder_resolution_rad) * p.encoder_resolution_rad
        fmax = self.robot.fsr_max_n
        fsr = {}
        for side, reading in (("left", clean.fsr_left_n), ("right", clean.fsr_right_n)):
            noisy = reading + self._fsr_bias[side] + p.fsr_noise_std_n * rng.standard_normal(4)
            fsr[side] = np.clip(noisy, 0.0, fmax)
        return SensorReadings(
            time_s=clean.time_s,
            joint_positions_rad=q,
            fsr_left_n=fsr["left"],
            fsr_right_n=fsr["right"],
            gyro_radps=clean.gyro_radps + self._gyro_bias + p.gyro_noise_std_radps * rng.standard_normal(3),
            accel_mps2=clean.accel_mps2 + self._accel_bias + p.accel_noise_std_mps2 * rng.standard_normal(3),
            torso_roll_pitch_rad=clean.torso_roll_pitch_rad + p.tilt_noise_std_rad * rng.standard_normal(2),
        )


def sim_factory(perturbations: Perturbations | None = None) -> Callable[..., Simulation]:
    """A simulator factory for :func:`~omnikick.runs.episode.run_kick` (``sim_factory=``) with these perturbations.

    The factory takes :class:`Simulation`'s arguments; it is picklable (for worker processes).
    """
    return partial(PerturbedSimulation, perturbations=perturbations if perturbations is not None
                   else Perturbations())
