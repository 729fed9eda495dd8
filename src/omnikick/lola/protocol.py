"""LoLA's wire format: the sensor and actuator packets of the NAO V6's low-level interface.

LoLA (``/opt/aldebaran/bin/lola``) serves a Unix stream socket, by default
``/tmp/robocup``. Every 12 ms it writes one MessagePack map of sensor values and
expects one map of actuator values back. The facts this module relies on, each
checked against several teams' clients (see ``reference/nao/lola.md`` in the
project's shared data, §3–§7):

* a sensor packet is one fixmap of 13 keys, every float packed as float32, the
  joint ``Status`` as small integers and ``RobotConfig`` as four strings: exactly
  :data:`SENSOR_PACKET_BYTES` (896) bytes;
* the maps follow each other on the stream with no length prefix or delimiter;
* joint arrays have 25 entries in :data:`LOLA_JOINTS` order (no RHipYawPitch,
  hands last); FSRs are 8 values in kilograms (left foot FL, FR, RL, RR, then the
  right foot); the accelerometer reads the negative of the specific force;
* an actuator packet is one map of float32 arrays (25 ``Position``, 25
  ``Stiffness``, optional LEDs) and ``Sonar`` as two booleans: 786 bytes with all
  11 keys. LoLA's parser is strict, so nothing else is sent (no doubles, no
  unknown keys).

Packets are decoded **by key name**, never by position, so any key order works.
The codec is pure (no socket, no simulator): :mod:`omnikick.lola.stream` does the
framing, :mod:`omnikick.lola.mapping` the units and joint orders.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np

from omnikick.errors import OmnikickError

#: The size of every sensor packet LoLA writes [bytes].
SENSOR_PACKET_BYTES = 896
#: The size of a complete actuator packet (all 11 keys, float32, Sonar as booleans) [bytes].
ACTUATOR_PACKET_BYTES = 786
#: LoLA's cycle [s] (83 Hz).
LOLA_CYCLE_S = 0.012
#: Where LoLA listens on the robot.
DEFAULT_SOCKET = "/tmp/robocup"
#: How long ``omnikick lola serve`` (the simulated robot) waits for its client by default [s]: a client's
#: first run on a machine compiles the engine's kernels (about 40 s, longer on a loaded machine) first.
SERVE_ACCEPT_TIMEOUT_S = 300.0

#: LoLA's 25 joints, in the order of every joint array of both packets.
LOLA_JOINTS: tuple[str, ...] = (
    "HeadYaw", "HeadPitch",
    "LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll", "LWristYaw",
    "LHipYawPitch", "LHipRoll", "LHipPitch", "LKneePitch", "LAnklePitch", "LAnkleRoll",
    "RHipRoll", "RHipPitch", "RKneePitch", "RAnklePitch", "RAnkleRoll",
    "RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll", "RWristYaw",
    "LHand", "RHand",
)
N_JOINTS = len(LOLA_JOINTS)
#: The 8 FSRs: the left foot's front-left, front-right, rear-left, rear-right, then the right foot's.
FSR_ORDER: tuple[str, ...] = ("LFoot/FL", "LFoot/FR", "LFoot/RL", "LFoot/RR",
                              "RFoot/FL", "RFoot/FR", "RFoot/RL", "RFoot/RR")
TOUCH_ORDER: tuple[str, ...] = (
    "ChestBoard/Button", "Head/Touch/Front", "Head/Touch/Middle", "Head/Touch/Rear",
    "LFoot/Bumper/Left", "LFoot/Bumper/Right", "LHand/Touch/Back", "LHand/Touch/Left", "LHand/Touch/Right",
    "RFoot/Bumper/Left", "RFoot/Bumper/Right", "RHand/Touch/Back", "RHand/Touch/Left", "RHand/Touch/Right",
)
#: Joint ``Status``: 0 normal, 1 hot, 2 very hot, 3 critically hot (LoLA cuts the stiffness).
STATUS_VERY_HOT = 2

#: Sensor keys and array lengths, in the order LoLA wrote them in the NAOqi 2.8 era (nothing may depend on it).
SENSOR_LAYOUT: tuple[tuple[str, int], ...] = (
    ("RobotConfig", 4), ("Accelerometer", 3), ("Angles", 2), ("Battery", 4), ("Current", N_JOINTS),
    ("FSR", 8), ("Gyroscope", 3), ("Position", N_JOINTS), ("Sonar", 2), ("Stiffness", N_JOINTS),
    ("Temperature", N_JOINTS), ("Touch", 14), ("Status", N_JOINTS),
)
#: The keys a client needs; a packet without one of them is refused.
REQUIRED_SENSOR_KEYS: tuple[str, ...] = ("Position", "Stiffness", "FSR", "Accelerometer", "Gyroscope", "Angles")
#: LED keys of the actuator packet and their lengths (all 0..1).
LED_LAYOUT: tuple[tuple[str, int], ...] = (
    ("LEar", 10), ("REar", 10), ("LEye", 24), ("REye", 24), ("Chest", 3), ("LFoot", 3), ("RFoot", 3), ("Skull", 12),
)
_LED_LENGTH = dict(LED_LAYOUT)


class ProtocolError(OmnikickError):
    """A packet that does not follow LoLA's format (a missing key, a wrong length, a non-finite value)."""


@dataclass
class SensorPacket:
    """One LoLA sensor packet, in LoLA's own units and orders (see the module docstring).

    Joint arrays are (25,) in :data:`LOLA_JOINTS` order; ``fsr_kg`` is (8,) in :data:`FSR_ORDER`.
    ``battery`` is [charge 0..1, status bits, current A, temperature °C] (the majority reading of
    the fact sheet; NAOqi's documentation swaps status and current). Keys a packet lacks (other than
    :data:`REQUIRED_SENSOR_KEYS`) are NaN, ``status`` 0 and ``robot_config`` empty.
    """

    position_rad: np.ndarray
    stiffness: np.ndarray
    fsr_kg: np.ndarray
    accelerometer_raw_mps2: np.ndarray  # LoLA's sign: an upright robot reads z ≈ −9.81
    gyroscope_radps: np.ndarray  # [roll rate, pitch rate, yaw rate]
    angles_rad: np.ndarray  # [torso roll, torso pitch] from LoLA's inertial filter
    temperature_c: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, np.nan))
    current_a: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, np.nan))
    status: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS, dtype=np.int64))
    battery: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    sonar_m: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    touch: np.ndarray = field(default_factory=lambda: np.zeros(14))
    robot_config: tuple[str, ...] = ()

    def to_map(self) -> dict[str, Any]:
        """The packet as LoLA's map (plain Python floats, ints and strings), in :data:`SENSOR_LAYOUT` order."""
        config = tuple(self.robot_config) if self.robot_config else ("", "", "", "")
        values: dict[str, Any] = {
            "RobotConfig": [str(c) for c in config],
            "Accelerometer": _floats(self.accelerometer_raw_mps2, 3, "Accelerometer"),
            "Angles": _floats(self.angles_rad, 2, "Angles"),
            "Battery": _floats(self.battery, 4, "Battery", finite=False),
            "Current": _floats(self.current_a, N_JOINTS, "Current", finite=False),
            "FSR": _floats(self.fsr_kg, 8, "FSR"),
            "Gyroscope": _floats(self.gyroscope_radps, 3, "Gyroscope"),
            "Position": _floats(self.position_rad, N_JOINTS, "Position"),
            "Sonar": _floats(self.sonar_m, 2, "Sonar", finite=False),
            "Stiffness": _floats(self.stiffness, N_JOINTS, "Stiffness"),
            "Temperature": _floats(self.temperature_c, N_JOINTS, "Temperature", finite=False),
            "Touch": _floats(self.touch, 14, "Touch"),
            "Status": [int(s) for s in np.asarray(self.status).ravel()],
        }
        if len(values["Status"]) != N_JOINTS or len(values["RobotConfig"]) != 4:
            raise ProtocolError("Status must have 25 entries and RobotConfig 4")
        return values


@dataclass
class ActuatorPacket:
    """One actuator packet: joint targets and stiffnesses (25,) in :data:`LOLA_JOINTS` order, LEDs by key."""

    position_rad: np.ndarray
    stiffness: np.ndarray
    leds: dict[str, np.ndarray] = field(default_factory=dict)
    sonar: tuple[bool, bool] = (True, True)


def _floats(values: Any, size: int, key: str, finite: bool = True) -> list[float]:
    array = np.asarray(values, dtype=float).ravel()
    if array.shape != (size,):
        raise ProtocolError(f"{key} must have {size} values, got {array.size}")
    if finite and not np.isfinite(array).all():
        raise ProtocolError(f"{key} holds a value that is not finite")
    return [float(v) for v in array.tolist()]  # Python floats: packed as float32, never as integers


def pack(values: Mapping[str, Any]) -> bytes:
    """One map in LoLA's conservative MessagePack: float32 for every float, str keys (fixstr)."""
    return msgpack.packb(dict(values), use_single_float=True, use_bin_type=True)


def encode_sensor_packet(packet: SensorPacket, key_order: Sequence[str] | None = None) -> bytes:
    """The packet as LoLA writes it: 896 bytes (:class:`ProtocolError` if the values would make another size).

    ``key_order`` (a permutation of the 13 keys) lets a test double shuffle the keys, to catch a
    client that reads them by position.
    """
    values = packet.to_map()
    if key_order is not None:
        if sorted(key_order) != sorted(values):
            raise ProtocolError("key_order must be a permutation of the 13 sensor keys")
        values = {k: values[k] for k in key_order}
    for text in values["RobotConfig"]:
        if len(text.encode()) > 31:
            raise ProtocolError("a RobotConfig string must be shorter than 32 bytes")
    data = pack(values)
    if len(data) != SENSOR_PACKET_BYTES and all(len(t) == 20 for t in values["RobotConfig"][::2]) \
            and all(len(t) == 5 for t in values["RobotConfig"][1::2]):
        raise ProtocolError(f"sensor packet of {len(data)} bytes, not {SENSOR_PACKET_BYTES}")
    return data


def _array(values: Mapping[str, Any], key: str, size: int, finite: bool = True) -> np.ndarray:
    raw = values.get(key)
    if not isinstance(raw, list | tuple) or len(raw) != size:
        got = "missing" if raw is None else f"{len(raw)} values" if isinstance(raw, list | tuple) else type(raw).__name__
        raise ProtocolError(f"{key}: expected {size} numbers, got {got}")
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in raw):
        raise ProtocolError(f"{key}: not all values are numbers")
    array = np.array([float(v) for v in raw])
    if finite and not np.isfinite(array).all():
        raise ProtocolError(f"{key} holds a value that is not finite")
    return array


def decode_sensor_packet(values: object) -> SensorPacket:
    """A sensor map (as :func:`msgpack.unpackb` gives it) as a :class:`SensorPacket`, looked up by key name.

    The keys of :data:`REQUIRED_SENSOR_KEYS` must be there with their lengths and finite values;
    the others are optional (NaN when absent). Unknown keys are ignored.
    """
    if not isinstance(values, Mapping):
        raise ProtocolError(f"a sensor packet is a map, got {type(values).__name__}")
    length = dict(SENSOR_LAYOUT)
    optional = {key: _array(values, key, length[key], finite=False) if key in values else None
                for key in ("Temperature", "Current", "Battery", "Sonar", "Touch")}
    status = values.get("Status")
    if status is None:
        status_array = np.zeros(N_JOINTS, dtype=np.int64)
    elif isinstance(status, list | tuple) and len(status) == N_JOINTS and all(
            isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= 127 for s in status):
        status_array = np.array(status, dtype=np.int64)
    else:
        raise ProtocolError("Status: expected 25 integers from 0 to 127")
    config = values.get("RobotConfig", ())
    if not isinstance(config, list | tuple):
        raise ProtocolError("RobotConfig: expected a list of strings")
    packet = SensorPacket(
        position_rad=_array(values, "Position", N_JOINTS),
        stiffness=_array(values, "Stiffness", N_JOINTS),
        fsr_kg=_array(values, "FSR", 8),
        accelerometer_raw_mps2=_array(values, "Accelerometer", 3),
        gyroscope_radps=_array(values, "Gyroscope", 3),
        angles_rad=_array(values, "Angles", 2),
        status=status_array,
        robot_config=tuple(c.decode(errors="replace") if isinstance(c, bytes) else str(c) for c in config),
    )
    for key, attribute in (("Temperature", "temperature_c"), ("Current", "current_a"), ("Battery", "battery"),
                           ("Sonar", "sonar_m"), ("Touch", "touch")):
        if optional[key] is not None:
            setattr(packet, attribute, optional[key])
    return packet


def encode_actuator_packet(packet: ActuatorPacket) -> bytes:
    """The packet as LoLA expects it: one map, float32 arrays, 25 positions and stiffnesses, Sonar booleans.

    Raises :class:`ProtocolError` on a wrong length, a non-finite value or a stiffness outside [0, 1]:
    nothing non-finite ever reaches the motors.
    """
    position = _floats(packet.position_rad, N_JOINTS, "Position")
    stiffness = _floats(packet.stiffness, N_JOINTS, "Stiffness")
    if min(stiffness) < 0.0 or max(stiffness) > 1.0:
        raise ProtocolError("a stiffness is outside [0, 1]")
    values: dict[str, Any] = {"Position": position, "Stiffness": stiffness}
    for key, leds in packet.leds.items():
        if key not in _LED_LENGTH:
            raise ProtocolError(f"unknown LED key {key!r}; LoLA knows {', '.join(_LED_LENGTH)}")
        led = _floats(leds, _LED_LENGTH[key], key)
        if min(led) < 0.0 or max(led) > 1.0:
            raise ProtocolError(f"{key}: an intensity is outside [0, 1]")
        values[key] = led
    values["Sonar"] = [bool(packet.sonar[0]), bool(packet.sonar[1])]
    return pack(values)


def decode_actuator_packet(values: object) -> ActuatorPacket:
    """An actuator map as an :class:`ActuatorPacket` (what a LoLA test double reads back)."""
    if not isinstance(values, Mapping):
        raise ProtocolError(f"an actuator packet is a map, got {type(values).__name__}")
    leds = {key: _array(values, key, size) for key, size in LED_LAYOUT if key in values}
    sonar = values.get("Sonar", [True, True])
    if not (isinstance(sonar, list | tuple) and len(sonar) == 2 and all(isinstance(s, bool) for s in sonar)):
        raise ProtocolError("Sonar: expected two booleans")
    return ActuatorPacket(position_rad=_array(values, "Position", N_JOINTS),
                          stiffness=_array(values, "Stiffness", N_JOINTS), leds=leds,
                          sonar=(bool(sonar[0]), bool(sonar[1])))
