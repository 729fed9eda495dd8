"""The ZMP errors outside the ball's impact: which sensor reads they leave out, and why.

``zmp_error_max_outside_impact_m`` and ``cop_error_max_outside_impact_m`` are the
single-support maxima without the two reads after the kick foot first meets the
ball (``IMPACT_READS``); the ``steady-balance`` objective scores them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from omnikick.kick import KickEngine, KickRequest
from omnikick.kick.parameters import load_parameters
from omnikick.optimize.objectives import get_objective
from omnikick.runs.episode import IMPACT_READS, SINGLE_SUPPORT_N, run_kick
from omnikick.sim.simulation import Simulation

FORWARD_EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "balanced_forward_kick.toml"


def _recorded_kick(monkeypatch: pytest.MonkeyPatch, ball_offset_x_m: float) -> tuple[dict, list, list, list]:
    """The forward example's kick with the simulated ball moved along x, the planner unaware.

    Returns the metrics; per sensor read the engine's (single support, FSR ZMP, reference) and
    the kick foot's FSR load; per control period whether the ball touched the foot.
    """
    engine_ticks: list[tuple[bool, np.ndarray | None, np.ndarray]] = []
    loads: list[float] = []
    touched: list[bool] = []
    params = load_parameters(FORWARD_EXAMPLE)
    kick_side = KickEngine(params=params).start(KickRequest(0.0)).kick_side
    step = KickEngine.step

    def recording_step(self: KickEngine, sensors):  # type: ignore[no-untyped-def]
        command = step(self, sensors)
        tel = self.last
        if tel is None or command.done:
            engine_ticks.append((False, None, np.zeros(2)))
        else:
            engine_ticks.append((tel.phase.single_support, tel.zmp_measured, tel.zmp_ref.copy()))
        return command

    class Recording(Simulation):
        def read_sensors(self):  # type: ignore[no-untyped-def]
            readings = super().read_sensors()
            fsr = readings.fsr_left_n if kick_side == "left" else readings.fsr_right_n
            loads.append(float(np.sum(fsr)))
            return readings

    def factory(robot, **kwargs):  # type: ignore[no-untyped-def]
        x, y = kwargs.pop("ball_xy")
        return Recording(robot, ball_xy=(x + ball_offset_x_m, y), **kwargs)

    monkeypatch.setattr(KickEngine, "step", recording_step)
    result = run_kick(KickRequest(0.0), params, sim_factory=factory, servo="legacy",  # the example's own servos
                      on_tick=lambda sim: touched.append(sim.ball_foot_contact()))
    return result.metrics, engine_ticks, loads, touched


@pytest.mark.parametrize("ball_offset_x_m", [-0.004, 0.0])
def test_outside_impact_leaves_out_the_two_reads_after_the_first_touch(monkeypatch: pytest.MonkeyPatch,
                                                                       ball_offset_x_m: float) -> None:
    metrics, ticks, loads, touched = _recorded_kick(monkeypatch, ball_offset_x_m)
    first_touch = touched.index(True)  # period p: read p + 1 ends it
    left_out = set(range(first_touch + 1, first_touch + 1 + IMPACT_READS))
    errors = {i: float(np.hypot(*(zmp - ref))) for i, (single, zmp, ref) in enumerate(ticks)
              if single and zmp is not None and loads[i] < SINGLE_SUPPORT_N}
    assert left_out <= set(errors), "the impact falls in single support"
    assert metrics["zmp_error_max_m"] == pytest.approx(max(errors.values()), abs=1e-12)
    outside = max(e for i, e in errors.items() if i not in left_out)
    assert metrics["zmp_error_max_outside_impact_m"] == pytest.approx(outside, abs=1e-12)
    assert metrics["cop_error_max_outside_impact_m"] <= metrics["cop_error_max_m"]


@pytest.mark.parametrize("ball_offset_x_m", [-0.004, 0.004])
def test_a_ball_a_few_millimetres_off_changes_the_largest_error_little(monkeypatch: pytest.MonkeyPatch,
                                                                        ball_offset_x_m: float) -> None:
    """The soft, unwedged strike (tests/behaviour/test_ball_strike.py) leaves no spike for a read to catch or miss.

    With the ball wedged between a stiff foot and the floor, the support foot's centre of
    pressure jumped 6.5 cm within 2 ms of the touch, and this example's largest error went from
    1.16 cm to 3.8 cm with the ball 4 mm nearer, depending on where in the 10 ms period the touch fell.
    """
    nominal, *_ = _recorded_kick(monkeypatch, 0.0)
    metrics, *_ = _recorded_kick(monkeypatch, ball_offset_x_m)
    assert not metrics["fell"] and metrics["ball_distance_m"] > 2.0
    for key in ("zmp_error_max_m", "cop_error_max_m"):
        assert metrics[key] == pytest.approx(nominal[key], rel=0.25)


def test_steady_balance_scores_the_errors_outside_the_impact() -> None:
    steady, balance = get_objective("steady-balance"), get_objective("balance")
    metrics = {"ball_distance_m": 2.5, "fell": False, "ground_strike": False,
               "zmp_error_max_m": 0.045, "cop_error_max_m": 0.046,
               "zmp_error_max_outside_impact_m": 0.011, "cop_error_max_outside_impact_m": 0.012}
    assert steady.score(metrics) == pytest.approx((0.012,))
    assert balance.score(metrics) == pytest.approx((0.046,))
    short = dict(metrics, ball_distance_m=1.5)  # the same 2 m floor and penalty as balance
    assert steady.score(short)[0] - 0.012 == pytest.approx(balance.score(short)[0] - 0.046)
    fallen = dict(metrics, fell=True)
    assert steady.score(fallen)[0] > 0.5
