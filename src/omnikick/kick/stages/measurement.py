"""The measurement stage: CoM and FSR ZMP in the ground frame G from the sensor readings (paper eq. 5)."""

from __future__ import annotations

import numpy as np

from omnikick.interface import SensorReadings
from omnikick.kick.model import LegModel
from omnikick.kick.recovery import sole_tilt
from omnikick.kinematics import tick
from omnikick.robot.nao import Side

SIDE_CODE = {"left": tick.LEFT, "right": tick.RIGHT}


class Measurement:
    """Forward kinematics of the measured legs with the support sole flat at its stand place.

    Args:
        model: the legs' tables.
        contact_n: ``balance.fsr_contact_n``: a foot whose FSRs read less in all bears nothing [N].

    Call :meth:`configure` with the support foot of each plan.
    """

    def __init__(self, model: LegModel, contact_n: float) -> None:
        self.model = model
        self.contact_n = contact_n
        self.forces = np.zeros((2, 4))  # the FSR readings of the last tick, rows left, right [N]
        self.support: Side = "right"
        self.support_sole = np.zeros(3)
        self._out = np.zeros(4)
        self._no_tilt = np.full(2, np.nan)

    def configure(self, support: Side, support_sole_m: np.ndarray) -> None:
        """Measure from now on with ``support`` standing at ``support_sole_m`` (3,) in G."""
        self.support = support
        self.support_sole = support_sole_m

    def readings(self, sensors: SensorReadings) -> tuple[np.ndarray | None, np.ndarray]:
        """The encoders (26,) (None if of the wrong shape) and the tilt (2,) (NaN if unusable).

        The FSR readings go into :attr:`forces` (2, 4), zeros for a foot whose array has the wrong
        shape or whose finite positive readings sum to less than ``contact_n``.
        """
        forces = self.forces
        for row, reading in enumerate((sensors.fsr_left_n, sensors.fsr_right_n)):
            f = np.asarray(reading, dtype=float)
            forces[row] = f if f.shape == (4,) else 0.0  # a missing foot's sensors add nothing
        if self.contact_n > 0.0:
            tick.drop_light_feet(forces, self.contact_n)  # a foot in the air: its offsets and noise are no pressure
        tilt = np.asarray(sensors.torso_roll_pitch_rad, dtype=float)
        if tilt.shape != (2,):
            tilt = tilt[:2] if tilt.size >= 2 and np.all(np.isfinite(tilt)) else self._no_tilt
        q = np.asarray(sensors.joint_positions_rad, dtype=float)
        return (q if q.shape == self.model.lower.shape else None), tilt

    def step(self, sensors: SensorReadings, upper_moment: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
        """CoM (2,) and FSR ZMP (2,) in G [m]; None where the readings are unusable.

        The inertial unit's tilt, when finite, replaces the torso's roll and pitch; the arms and
        head hold their posture, so their share comes from the command's ``upper_moment`` (3,)
        [kg m]. One kernel call (:func:`omnikick.kinematics.tick.measure`).
        """
        q, tilt = self.readings(sensors)
        if q is None:
            return None, None
        m, out = self.model, self._out
        found = tick.measure(q, SIDE_CODE[self.support], tilt, upper_moment, self.support_sole, self.forces, m.packed,
                             out)
        if found == 0:
            return None, None
        return out[:2].copy(), (out[2:].copy() if found == 2 else None)

    def support_tilt(self, sensors: SensorReadings) -> tuple[float, float] | None:
        """:func:`omnikick.kick.recovery.sole_tilt` of the support sole from the encoders and the inertial unit.

        None if the readings are unusable.
        """
        q, tilt = self.readings(sensors)
        if q is None or not (np.all(np.isfinite(q)) and np.all(np.isfinite(tilt))):
            return None
        m = self.model
        tick.legs_fk(q, m.joints, m.offsets, m.k, m.k2, m.pos, m.rot)
        return sole_tilt(m.rot[SIDE_CODE[self.support], 5], float(tilt[0]), float(tilt[1]))
