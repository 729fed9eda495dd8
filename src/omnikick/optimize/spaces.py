"""Named, bounded parameter spaces of the optimizer over dotted fields of the parameter file (DESIGN §6).

A space is a tuple of :class:`Dimension` s. Each dimension is one coordinate of
the optimizer's vector, with closed bounds ``[low, high]`` in the unit of the
fields it sets, and sets one or more dotted fields of
:class:`~omnikick.kick.parameters.KickParameters` (the paper's run 2 moves the
via-point with one scalar: ``kick.via`` sets ``kick.via_x``, ``kick.via_y`` and
``kick.via_z`` together). Bounds are checked against
:data:`~omnikick.kick.parameters.FIELD_RANGES` when a space is built, so a space
can only narrow what the parameter file allows.

The spaces ``run1``, ``run2`` and ``run3`` are the paper's Table 1 runs (§6);
``full`` adds the "additional parameters" the paper proposes: the retraction
point (distance and the time to reach it), the end point (follow-through), the
lift and strike heights, the kick-limit margins and the ZMP target offsets.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from omnikick.errors import ParameterError
from omnikick.kick.parameters import FIELD_RANGES, KickParameters, with_overrides


@dataclass(frozen=True)
class Dimension:
    """One coordinate of the optimizer's vector.

    Attributes:
        name: The optimizer's parameter name (a dotted field, or ``kick.via`` for the shared via scalar).
        low: Lower bound, in the unit of ``targets`` [field unit].
        high: Upper bound [field unit].
        targets: The dotted fields this coordinate sets, all to the same value.

    """

    name: str
    low: float
    high: float
    targets: tuple[str, ...]

    def __post_init__(self) -> None:
        if not self.targets:
            raise ParameterError(f"dimension {self.name} sets no field", field=self.name)
        if not self.low < self.high:
            raise ParameterError(f"dimension {self.name}: bounds [{self.low:g}, {self.high:g}] are empty",
                                 field=self.name)
        for target in self.targets:
            if target not in FIELD_RANGES:
                raise ParameterError(f"dimension {self.name}: '{target}' is not a numeric parameter", field=target)
            low, high = FIELD_RANGES[target]
            if self.low < low or self.high > high:
                raise ParameterError(f"dimension {self.name}: bounds [{self.low:g}, {self.high:g}] leave the valid "
                                     f"range [{low:g}, {high:g}] of {target}", field=target)

    def value_of(self, params: KickParameters) -> float:
        """The coordinate of ``params``: the mean of its target fields, clipped into the bounds [field unit]."""
        values = [float(getattr(getattr(params, t.split(".")[0]), t.split(".")[1])) for t in self.targets]
        return float(np.clip(np.mean(values), self.low, self.high))


@dataclass(frozen=True)
class ParameterSpace:
    """A named, ordered set of dimensions; maps a vector (or a ``{name: value}`` mapping) onto parameters."""

    name: str
    description: str
    dimensions: tuple[Dimension, ...]

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names in vector order."""
        return tuple(d.name for d in self.dimensions)

    @property
    def size(self) -> int:
        """Number of dimensions (the paper's "Dimensions" column)."""
        return len(self.dimensions)

    @property
    def bounds(self) -> np.ndarray:
        """``[[low, high], ...]`` in vector order, (d, 2)."""
        return np.array([[d.low, d.high] for d in self.dimensions])

    def as_mapping(self, values: Mapping[str, float] | Sequence[float] | np.ndarray) -> dict[str, float]:
        """``{name: value}`` of a vector (d,) or a mapping with exactly this space's names."""
        if isinstance(values, Mapping):
            if set(values) != set(self.names):
                raise ParameterError(f"space {self.name} expects values for {', '.join(self.names)}, "
                                     f"got {', '.join(map(str, values))}", field=self.name)
            return {name: float(values[name]) for name in self.names}
        vector = np.asarray(values, dtype=float).reshape(-1)
        if vector.shape != (self.size,):
            raise ParameterError(f"space {self.name} has {self.size} dimensions, got a vector of {vector.size}",
                                 field=self.name)
        return dict(zip(self.names, (float(v) for v in vector), strict=True))

    def overrides(self, values: Mapping[str, float] | Sequence[float] | np.ndarray) -> dict[str, float]:
        """The dotted-field overrides ``{field: value}`` that ``values`` stand for."""
        mapping = self.as_mapping(values)
        return {target: mapping[d.name] for d in self.dimensions for target in d.targets}

    def to_parameters(self, values: Mapping[str, float] | Sequence[float] | np.ndarray,
                      base: KickParameters) -> KickParameters:
        """``base`` with this space's fields set from ``values`` (validated by :func:`with_overrides`)."""
        return with_overrides(base, self.overrides(values))

    def from_parameters(self, params: KickParameters) -> dict[str, float]:
        """The point of this space that ``params`` is nearest to, ``{name: value}`` (each clipped into bounds)."""
        return {d.name: d.value_of(params) for d in self.dimensions}

    def vector(self, params: KickParameters) -> np.ndarray:
        """:meth:`from_parameters` as a vector, (d,)."""
        return np.array(list(self.from_parameters(params).values()))


def _field(name: str, low: float | None = None, high: float | None = None) -> Dimension:
    """A dimension over one field; bounds default to its full valid range."""
    valid_low, valid_high = FIELD_RANGES[name]
    return Dimension(name, valid_low if low is None else low, valid_high if high is None else high, (name,))


# Narrowed bounds. T below 0.12 s asks the leg for more than its speed limits; above 1.5 s the
# foot pushes the ball rather than kicking it (measured: T = 1.18 s moves the ball ~0.1 m here).
_DURATION = _field("kick.duration_s", 0.12, 1.5)
_PERCENT = _field("kick.percent", 0.1, 0.9)
_VIA = (_field("kick.via_x", 0.05, 0.95), _field("kick.via_y", 0.05, 0.95), _field("kick.via_z", 0.05, 0.95))
_VIA_SCALAR = Dimension("kick.via", 0.05, 0.95, ("kick.via_x", "kick.via_y", "kick.via_z"))
_RETRACTION = _field("foot.retraction_m", 0.04, 0.18)
_RETRACT_TIME = _field("phases.retract_s", 0.15, 0.8)
_FOLLOW_THROUGH = _field("foot.follow_through_m", 0.0, 0.2)

_FOOT_HEIGHTS = (_field("foot.lift_height_m", 0.02, 0.08), _field("foot.strike_height_m", 0.0, 0.05))
_ZMP_OFFSETS = (_field("balance.zmp_offset_x_m", -0.01, 0.03), _field("balance.zmp_offset_y_m", -0.01, 0.025))

#: The forward kick's shape and timing and the balance controller's gains (the ``balance`` space).
_BALANCE = (_DURATION, _PERCENT, *_VIA, _RETRACTION, _FOLLOW_THROUGH,
            _field("phases.lift_s", 0.2, 0.8),
            _RETRACT_TIME,
            _field("phases.return_s", 0.2, 1.0),
            _field("balance.zmp_feedback_gain", 0.0, 0.9),
            _field("balance.zmp_feedback_x_fraction", 0.0, 1.0),
            _field("balance.multibody_compensation", 0.0, 1.0),
            _field("balance.servo_bandwidth_radps", 0.0, 80.0),
            _field("balance.ankle_zmp_gain", 0.0, 20.0),
            _field("balance.gyro_damping_pitch_s", 0.0, 0.08),
            _field("balance.gyro_damping_roll_s", 0.0, 0.08))

#: The spaces by name.
SPACES: dict[str, ParameterSpace] = {
    space.name: space
    for space in (
        ParameterSpace("run1", "paper Table 1 run 1: duration T and percent", (_DURATION, _PERCENT)),
        ParameterSpace("run2", "paper Table 1 run 2: T, percent and one via-point fraction for x, y and z",
                       (_DURATION, _PERCENT, _VIA_SCALAR)),
        ParameterSpace("run3", "paper Table 1 run 3: T, percent and the via-point fractions vx, vy, vz",
                       (_DURATION, _PERCENT, *_VIA)),
        ParameterSpace("full", "run3 plus the paper's additional parameters: retraction point and its time, "
                       "end point, lift and strike heights, kick-limit margin, ZMP target offsets",
                       (_DURATION, _PERCENT, *_VIA, _RETRACTION, _RETRACT_TIME, _FOLLOW_THROUGH, *_FOOT_HEIGHTS,
                        _field("limits.margin_m", 0.0, 0.03), *_ZMP_OFFSETS)),
        ParameterSpace("balance", "the forward kick's shape and timing with the balance controller's gains: "
                       "what the ZMP error in single support depends on",
                       _BALANCE),
        ParameterSpace("balance-wide", "balance plus the ZMP target offsets, the shift and put-down times, "
                       "the lift and strike heights, the reach margin of the kick limits, the return's blend "
                       "time, the feedback's leak time constants, the support hip's gyro damping and the kick foot's "
                       "unloading before the lift",
                       (*_BALANCE, *_ZMP_OFFSETS,
                        _field("phases.shift_s", 0.4, 1.5),
                        _field("phases.put_down_s", 0.2, 0.8),
                        *_FOOT_HEIGHTS,
                        _field("limits.reach_margin_m", 0.0, 0.03),
                        _field("foot.return_blend_s", 0.05, 0.8),
                        _field("balance.feedback_leak_s", 0.1, 2.0),
                        _field("balance.ankle_leak_s", 0.1, 5.0),
                        _field("balance.gyro_damping_hip_pitch_s", -0.05, 0.08),
                        _field("foot.unload_gain", 0.0, 0.02),
                        _field("foot.unload_max_m", 0.0, 0.015))),
    )
}


def get_space(name: str) -> ParameterSpace:
    """The space called ``name``, or a :class:`ParameterError` listing the valid names."""
    try:
        return SPACES[name]
    except KeyError:
        raise ParameterError(f"unknown parameter space {name!r}; valid spaces: {', '.join(SPACES)}",
                             field="space") from None
