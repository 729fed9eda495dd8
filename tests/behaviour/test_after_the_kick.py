"""After the put-down, on soft servos: the robot may rock onto either foot's outer edge."""

from __future__ import annotations

from omnikick.kick.parameters import default_parameters, with_overrides
from omnikick.kick.planner import KickRequest
from omnikick.runs.episode import kick_sim_factory, run_kick


def test_the_kick_ankle_damps_a_rock_onto_the_kick_foot() -> None:
    """The ``hulks`` servos' −45° kick of ``omnikick transfer`` at the NAO's 12 ms (perturbed, seed 234).

    After the shift back the robot rocks from foot to foot, the centre of pressure out to the outer edge
    of one sole and then of the other, with a growing swing. Without the kick ankle's roll damping it falls
    (measured: it tips over the kick foot's edge 1.2 s after the shift back); with it, it stands still
    within 0.5 s of the timetable's end. The strike and the ball are the same either way. The hip yaw's
    lead (``foot.yaw_servo_lead``, off by default) and the kick foot's encoder feedback
    (``foot.hip_yaw_feedback``, ``foot.strike_tracking``, on by default) stay off: they change this
    strike, and after it the robot no longer rocks that far.
    """
    def kick(damping: float) -> dict[str, float | bool | str]:
        params = with_overrides(default_parameters(), {"balance.gyro_damping_roll_kick_nms": damping,
                                                       "foot.yaw_servo_lead": 0.0, "foot.hip_yaw_feedback": 0.0,
                                                       "foot.strike_tracking": 0.0})
        return dict(run_kick(KickRequest(-45.0), params, seed=234, sim_factory=kick_sim_factory(1.0),
                             servo="hulks", control_dt_s=0.012).metrics)

    damped, plain = kick(default_parameters().balance.gyro_damping_roll_kick_nms), kick(0.0)
    assert plain["fell"] is True
    assert damped["fell"] is False and damped["hold_s"] < 0.5
    assert abs(float(damped["ball_distance_m"]) - float(plain["ball_distance_m"])) < 1e-6  # the ball rolls alone
    assert float(damped["ball_distance_m"]) > 1.5 and float(damped["direction_error_deg"]) < 10.0
    assert abs(float(damped["direction_error_deg"]) - float(plain["direction_error_deg"])) < 1e-4
