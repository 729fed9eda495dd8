"""The shared hip yaw on soft servos: its encoder feedback and the strike's tracking (on by default), and its lead.

The lead (``foot.yaw_servo_lead`` = 1, off by default) is measured with the feedback off
(:data:`NO_FEEDBACK`), as it was made.
"""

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
#: The kick foot's encoder feedback off (:mod:`omnikick.kick.stages.tracking`).
NO_FEEDBACK = {"foot.hip_yaw_feedback": 0.0, "foot.strike_tracking": 0.0}


def _strike_lag_deg(lead: float) -> tuple[float, bool]:
    """The largest |planned − measured| HipYawPitch in the strike of the ``hulks`` −45° kick at 12 ms [deg], and fell."""
    params = with_overrides(default_parameters(), {**NO_FEEDBACK, "foot.yaw_servo_lead": lead})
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
        params = with_overrides(default_parameters(), {**ROBUST_RUN3, **NO_FEEDBACK, "foot.yaw_servo_lead": lead})
        return dict(run_kick(KickRequest(-45.0), params, seed=234, sim_factory=kick_sim_factory(1.0),
                             servo="hulks", control_dt_s=0.012).metrics)

    plain, led = kick(0.0), kick(1.0)
    assert plain["fell"] is False and float(plain["direction_error_deg"]) > 15.0
    assert led["fell"] is False and float(led["direction_error_deg"]) < 10.0
    assert float(led["ball_distance_m"]) > 1.8


def _kick(direction_deg: float, overrides: dict[str, float], perturbed_seed: int | None = None,
          servo: str = "hulks", control_dt_s: float = 0.012) -> dict[str, float | bool | str]:
    params = with_overrides(default_parameters(), overrides) if overrides else None
    extra = {} if perturbed_seed is None else {"seed": perturbed_seed, "sim_factory": kick_sim_factory(1.0)}
    return dict(run_kick(KickRequest(direction_deg), params, servo=servo, control_dt_s=control_dt_s,
                         **extra).metrics)  # type: ignore[arg-type]


def test_the_encoder_feedback_sends_the_robust_run3_kick_where_asked() -> None:
    """The ``transfer`` kick of the robust run 3 that went 16.5° off (``hulks`` −45° at 12 ms, perturbed, seed 234).

    With the shipped feedback on the hip yaw and across the strike's line it goes 0.2° off (measured).
    """
    plain = _kick(-45.0, {**ROBUST_RUN3, **NO_FEEDBACK}, perturbed_seed=234)
    fed = _kick(-45.0, ROBUST_RUN3, perturbed_seed=234)
    assert plain["fell"] is False and float(plain["direction_error_deg"]) > 15.0
    assert fed["fell"] is False and float(fed["direction_error_deg"]) < 5.0
    assert float(fed["ball_distance_m"]) > 1.8


def test_the_encoder_feedback_aims_the_soft_servos_angled_kicks_and_keeps_the_forward_kick() -> None:
    """Defaults: ``hulks`` −45° at 12 ms 8.1° → 4.0° off; ``datasheet`` forward 2.885 → 2.756 m (measured).

    The forward strike does not turn the hip yaw; what the tracking across its line moves costs it 13 cm.
    """
    plain, fed = _kick(-45.0, NO_FEEDBACK), _kick(-45.0, {})
    assert not plain["fell"] and not fed["fell"]
    assert float(fed["direction_error_deg"]) < 0.7 * float(plain["direction_error_deg"])
    ahead, ahead_fed = (_kick(0.0, o, servo="datasheet", control_dt_s=0.01) for o in (NO_FEEDBACK, {}))
    assert not ahead_fed["fell"] and float(ahead_fed["direction_error_deg"]) < 5.0
    assert float(ahead_fed["ball_distance_m"]) > 2.5
    assert abs(float(ahead_fed["ball_distance_m"]) - float(ahead["ball_distance_m"])) < 0.2
