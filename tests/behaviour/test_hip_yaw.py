"""The shared hip yaw's lead (``foot.yaw_servo_lead`` = 1; off by default) on soft servos: the joint follows a turning foot."""

from __future__ import annotations

import numpy as np

from omnikick.interface import JointCommand
from omnikick.kick.engine import HIP_YAW_PITCH, KickEngine
from omnikick.kick.parameters import default_parameters, with_overrides
from omnikick.kick.phases import Phase
from omnikick.kick.planner import KickRequest
from omnikick.runs.episode import SETTLE_S, kick_sim_factory, run_kick
from omnikick.sim.simulation import Simulation

#: The robust Table 1 run 3's best parameters (``omnikick table1 --robust 6 --servo datasheet soft stiff
#: webots simrobot hulks``), where they differ from the packaged defaults.
ROBUST_RUN3 = {"kick.duration_s": 0.128970455871705, "kick.percent": 0.6842679337757521,
               "kick.via_x": 0.622073783391017, "kick.via_y": 0.5657405688527392, "kick.via_z": 0.5933117956255622}


def _strike_lag_deg(lead: float) -> tuple[float, bool]:
    """The largest |planned − measured| HipYawPitch in the strike of the ``hulks`` −45° kick at 12 ms [deg], and fell."""
    params = with_overrides(default_parameters(), {"foot.yaw_servo_lead": lead})
    engine = KickEngine(params=params, control_dt_s=0.012, servo="hulks")
    plan = engine.start(KickRequest(-45.0))
    sim = Simulation(control_dt_s=engine.dt, ball_xy=(float(plan.ball_xy_m[0]), float(plan.ball_xy_m[1])),
                     servo="hulks")
    sim.reset(engine.stand_q)
    sim.apply(JointCommand(engine.stand_q.copy(), np.ones_like(engine.stand_q), Phase.IDLE.value))
    for _ in range(int(round(SETTLE_S / engine.dt))):
        sim.step()
    lags = []
    for _ in range(int(round(4.0 / engine.dt))):
        command = engine.step(sim.read_sensors())
        sim.apply(command)
        sim.step()
        assert engine.last is not None
        if engine.last.phase is Phase.KICK:
            planned = engine.posture.q[HIP_YAW_PITCH[0]]
            lags.append(abs(planned - sim.read_sensors().joint_positions_rad[HIP_YAW_PITCH[0]]))
    return float(np.degrees(max(lags))), sim.fell()


def test_the_hip_yaw_trails_the_plan_less_with_its_lead() -> None:
    """``hulks`` (k_p 21 N·m/rad): in the strike the joint trailed its plan by 5.7° at most, 4.0° with the lead (measured)."""
    plain, plain_fell = _strike_lag_deg(0.0)
    led, led_fell = _strike_lag_deg(1.0)
    assert not plain_fell and not led_fell
    assert plain > 4.5 and led < 0.8 * plain


def test_the_robust_run3_kick_goes_where_asked_on_soft_servos() -> None:
    """The ``transfer`` kick that went 16.5° off: robust run 3, ``hulks`` −45° at 12 ms, perturbed (seed 234).

    Its ball lay 1.7 cm to the inner side of the strike's line; the trailing hip yaw turned the foot so that
    it met the ball late, with its sole's front inner corner. With the lead it goes 9.6° off (measured).
    """
    def kick(lead: float) -> dict[str, float | bool | str]:
        params = with_overrides(default_parameters(), {**ROBUST_RUN3, "foot.yaw_servo_lead": lead})
        return dict(run_kick(KickRequest(-45.0), params, seed=234, sim_factory=kick_sim_factory(1.0),
                             servo="hulks", control_dt_s=0.012).metrics)

    plain, led = kick(0.0), kick(1.0)
    assert plain["fell"] is False and float(plain["direction_error_deg"]) > 15.0
    assert led["fell"] is False and float(led["direction_error_deg"]) < 10.0
    assert float(led["ball_distance_m"]) > 1.8
