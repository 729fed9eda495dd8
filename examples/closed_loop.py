"""Drive the kick engine yourself, tick by tick, as a robot framework would.

The simulator stands in for the robot here; on a real NAO, ``read_sensors`` and
``apply`` are your framework's sensor read and servo write.

    python examples/closed_loop.py --direction 30
"""

from __future__ import annotations

import argparse

from omnikick.kick import KickEngine, KickRequest
from omnikick.sim.simulation import Simulation


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--direction", type=float, default=0.0, help="kick direction [deg], 0 = ahead")
    args = parser.parse_args()

    engine = KickEngine()  # NAO H25 V6, packaged parameters, 10 ms control period
    plan = engine.start(KickRequest(args.direction))
    print(f"kicking with the {plan.kick_side} foot ({plan.surface}), ball at {plan.ball_xy_m.round(3)} m")

    robot = Simulation(ball_xy=tuple(plan.ball_xy_m), control_dt_s=engine.dt)
    robot.reset(engine.stand_q)
    phase = ""
    while True:
        command = engine.step(robot.read_sensors())  # one tick: sensors in, joint targets out
        robot.apply(command)
        robot.step()
        if command.phase != phase:
            phase = command.phase
            print(f"{robot.time_s:5.2f} s  {phase}")
        if command.done:
            break
    truth = robot.truth()
    print(f"done; fell: {robot.fell()}, ball now at {truth.ball_pos_m[:2].round(3)} m and rolling")


if __name__ == "__main__":
    main()
