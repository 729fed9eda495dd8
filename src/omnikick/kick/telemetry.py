"""What the engine tells about a tick besides the joint targets: its telemetry, in the command it returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from omnikick.interface import JointCommand
from omnikick.kick.phases import Phase


class Telemetry(NamedTuple):
    """What the engine computed at one tick, for metrics and plots (ground frame G, m).

    Immutable; a named tuple rather than a frozen dataclass, which takes four times as long to make
    (the engine makes one every tick).
    """

    time_s: float
    phase: Phase
    zmp_ref: np.ndarray  # desired ZMP (2,); the preview may track a compensated reference
    zmp_measured: np.ndarray | None  # FSR ZMP (2,), None when no foot force
    zmp_model: np.ndarray  # preview model ZMP C x (2,)
    com_target: np.ndarray  # (2,)
    com_estimate: np.ndarray  # observer (2,)
    com_commanded: np.ndarray  # CoM of the commanded joints (3,), model
    kick_sole_target: np.ndarray  # (3,)
    ik_reachable: bool
    fsr_saturated: int = 0  # FSRs (of 8) at or above their range this tick, used at the range


@dataclass
class KickCommand(JointCommand):
    """A :class:`~omnikick.interface.JointCommand` with the tick's :class:`Telemetry`.

    ``telemetry`` is None where the engine only held a pose: before a kick, or after it
    without ``balance_after_kick``.
    """

    telemetry: Telemetry | None = None
