"""LoLA's codec, framing, socket client and mapping against an independent reference.

The reference is the fact sheet ``reference/nao/lola.md`` (§3–§7), not the code under
test: packets are built here byte by byte with :mod:`struct` (no msgpack library),
exactly as §3 describes them (a fixmap, fixstr keys, array16 for 25-element arrays,
fixarray for shorter ones, float32 for every float, positive fixint for ``Status``),
and actuator packets are read back by a small strict parser written here that accepts
only what LoLA's parser does (fixmap, fixstr, fixarray/array16, float32, bool). The
joint table of §6 and the FSR order of §7 are written out again below. All float
values are multiples of a power of two, so float32 represents them exactly and
comparisons are exact. The socket tests run against a real listening Unix socket.
"""

from __future__ import annotations

import math
import socket
import struct
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from omnikick.balance.zmp import GRAVITY_MPS2
from omnikick.lola.mapping import fsr_kg, lola_accelerometer, sensor_readings, to_engine_joints, to_lola_joints
from omnikick.lola.protocol import (
    LOLA_JOINTS,
    ActuatorPacket,
    ProtocolError,
    SensorPacket,
    decode_actuator_packet,
    decode_sensor_packet,
    encode_actuator_packet,
    encode_sensor_packet,
)
from omnikick.lola.stream import LolaConnection, LolaLost, PacketStream, StaleData
from omnikick.robot.nao import JOINT_NAMES

# ---------------------------------------------------------------------------------------------
# The fact sheet, written out again
# ---------------------------------------------------------------------------------------------

#: §3: the sensor keys in HU-old's order.
HU_OLD_ORDER = ("RobotConfig", "Accelerometer", "Angles", "Battery", "Current", "FSR", "Gyroscope",
                "Position", "Sonar", "Stiffness", "Temperature", "Touch", "Status")
#: §3: the size of every sensor packet [bytes].
SENSOR_BYTES = 896
#: §3: the size of an actuator packet with all 11 keys [bytes].
FULL_ACTUATOR_BYTES = 786
#: §6: LoLA's 25 joints, in order.
LOLA_NAMES = ("HeadYaw", "HeadPitch", "LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll", "LWristYaw",
              "LHipYawPitch", "LHipRoll", "LHipPitch", "LKneePitch", "LAnklePitch", "LAnkleRoll",
              "RHipRoll", "RHipPitch", "RKneePitch", "RAnklePitch", "RAnkleRoll",
              "RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll", "RWristYaw", "LHand", "RHand")
#: §6: for each LoLA index, the NAOqi Body index (26 joints; 14, RHipYawPitch, is not in LoLA).
NAOQI_INDEX_OF_LOLA = (0, 1, 2, 3, 4, 5, 6, 8, 9, 10, 11, 12, 13, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 7, 25)
R_HIP_YAW_PITCH_NAOQI = 14
L_HIP_YAW_PITCH_LOLA = 7
#: §5: the LED keys of the actuator packet and their lengths.
LED_LENGTHS = {"LEar": 10, "REar": 10, "LEye": 24, "REye": 24, "Chest": 3, "LFoot": 3, "RFoot": 3, "Skull": 12}
#: The keys a client cannot do without (the module's contract: joints, FSRs and the inertial unit).
REQUIRED_KEYS = ("Position", "Stiffness", "FSR", "Accelerometer", "Gyroscope", "Angles")


# ---------------------------------------------------------------------------------------------
# A MessagePack writer and a strict reader, by hand (§3)
# ---------------------------------------------------------------------------------------------

def fixstr(text: str) -> bytes:
    """A fixstr: 0xa0 | length, then the UTF-8 bytes (fewer than 32)."""
    data = text.encode()
    if len(data) > 31:
        raise ValueError(f"{text!r} does not fit a fixstr")
    return bytes([0xA0 | len(data)]) + data


def float32(value: float) -> bytes:
    """A float32: 0xca, then the big-endian IEEE single."""
    return b"\xca" + struct.pack(">f", value)


def array_header(length: int) -> bytes:
    """A fixarray header (0x90 | length) below 16 entries, an array16 header (0xdc, big-endian uint16) above."""
    return bytes([0x90 | length]) if length < 16 else b"\xdc" + struct.pack(">H", length)


def element(value: Any) -> bytes:
    """One element: str → fixstr, bool → 0xc3/0xc2, int → positive fixint, float → float32."""
    if isinstance(value, str):
        return fixstr(value)
    if isinstance(value, bool):
        return b"\xc3" if value else b"\xc2"
    if isinstance(value, int):
        if not 0 <= value < 128:
            raise ValueError(f"{value} is not a positive fixint")
        return bytes([value])
    return float32(value)


def entry(key: str, values: list[Any]) -> bytes:
    """One key and its array."""
    return fixstr(key) + array_header(len(values)) + b"".join(element(v) for v in values)


def build_map(items: list[tuple[str, list[Any]]]) -> bytes:
    """A fixmap of ``items`` in the given order."""
    if len(items) > 15:
        raise ValueError("a fixmap holds at most 15 entries")
    return bytes([0x80 | len(items)]) + b"".join(entry(k, v) for k, v in items)


def sensor_values(shift: float = 0.0) -> dict[str, list[Any]]:
    """A full set of sensor values, all exact in float32; ``shift`` (a multiple of 1/8) moves the positions."""
    return {
        "RobotConfig": ["P0000073A07S94700012", "6.0.0", "P0000074A05S93M00061", "6.0.0"],
        "Accelerometer": [0.125, -0.25, -9.75],
        "Angles": [0.0625, -0.125],
        "Battery": [0.875, -32708.0, -1.25, 27.5],
        "Current": [(i % 5) * 0.125 for i in range(25)],
        "FSR": [0.5, 0.625, 0.75, 0.875, 1.0, 1.125, 1.25, 1.375],
        "Gyroscope": [0.03125, -0.0625, 0.5],
        "Position": [(i - 12) / 8 + shift for i in range(25)],
        "Sonar": [0.75, 2.5],
        "Stiffness": [i / 32 for i in range(25)],
        "Temperature": [30.0 + i / 4 for i in range(25)],
        "Touch": [1.0 if i in (0, 5) else 0.0 for i in range(14)],
        "Status": [i % 4 for i in range(25)],
    }


def build_sensor_packet(values: dict[str, list[Any]], order: tuple[str, ...] | list[str] = HU_OLD_ORDER) -> bytes:
    """The sensor packet of ``values`` with its keys in ``order``."""
    return build_map([(key, values[key]) for key in order])


def sensor_packet_object(values: dict[str, list[Any]]) -> SensorPacket:
    """The same values as the module's :class:`SensorPacket`."""
    return SensorPacket(
        position_rad=np.array(values["Position"]), stiffness=np.array(values["Stiffness"]),
        fsr_kg=np.array(values["FSR"]), accelerometer_raw_mps2=np.array(values["Accelerometer"]),
        gyroscope_radps=np.array(values["Gyroscope"]), angles_rad=np.array(values["Angles"]),
        temperature_c=np.array(values["Temperature"]), current_a=np.array(values["Current"]),
        status=np.array(values["Status"]), battery=np.array(values["Battery"]), sonar_m=np.array(values["Sonar"]),
        touch=np.array(values["Touch"]), robot_config=tuple(values["RobotConfig"]),
    )


def assert_sensor_fields(packet: SensorPacket, values: dict[str, list[Any]]) -> None:
    """Every field of a decoded packet equals the value of its key."""
    assert_array_equal(packet.position_rad, values["Position"])
    assert_array_equal(packet.stiffness, values["Stiffness"])
    assert_array_equal(packet.fsr_kg, values["FSR"])
    assert_array_equal(packet.accelerometer_raw_mps2, values["Accelerometer"])
    assert_array_equal(packet.gyroscope_radps, values["Gyroscope"])
    assert_array_equal(packet.angles_rad, values["Angles"])
    assert_array_equal(packet.battery, values["Battery"])
    assert_array_equal(packet.temperature_c, values["Temperature"])
    assert_array_equal(packet.current_a, values["Current"])
    assert_array_equal(packet.sonar_m, values["Sonar"])
    assert_array_equal(packet.touch, values["Touch"])
    assert packet.status.tolist() == values["Status"]
    assert all(isinstance(s, int) for s in packet.status.tolist())
    assert tuple(packet.robot_config) == tuple(values["RobotConfig"])


def parse_strict(data: bytes, pos: int = 0) -> tuple[Any, int]:
    """One object at ``pos`` and the offset after it, accepting only LoLA's types (§3); ValueError otherwise."""
    marker = data[pos]
    if 0x80 <= marker <= 0x8F:
        result: dict[str, Any] = {}
        pos += 1
        for _ in range(marker & 0x0F):
            if not 0xA0 <= data[pos] <= 0xBF:
                raise ValueError(f"map key at {pos} is not a fixstr (marker {data[pos]:#04x})")
            key, pos = parse_strict(data, pos)
            if key in result:
                raise ValueError(f"duplicate key {key!r}")
            result[key], pos = parse_strict(data, pos)
        return result, pos
    if 0xA0 <= marker <= 0xBF:
        length = marker & 0x1F
        return data[pos + 1:pos + 1 + length].decode(), pos + 1 + length
    if 0x90 <= marker <= 0x9F or marker == 0xDC:
        if marker == 0xDC:
            (length,) = struct.unpack_from(">H", data, pos + 1)
            if length < 16:
                raise ValueError(f"array16 of {length} entries at {pos}: a fixarray was due")
            pos += 3
        else:
            length, pos = marker & 0x0F, pos + 1
        items = []
        for _ in range(length):
            item, pos = parse_strict(data, pos)
            items.append(item)
        return items, pos
    if marker == 0xCA:
        return struct.unpack_from(">f", data, pos + 1)[0], pos + 5
    if marker in (0xC2, 0xC3):
        return marker == 0xC3, pos + 1
    raise ValueError(f"marker {marker:#04x} at {pos} is not one LoLA accepts")


def parse_strict_packet(data: bytes) -> dict[str, Any]:
    """A whole packet: exactly one map, nothing left over."""
    result, end = parse_strict(data)
    if end != len(data) or not isinstance(result, dict):
        raise ValueError(f"one map of {end} bytes, then {len(data) - end} more")
    return result


# ---------------------------------------------------------------------------------------------
# 1. The sensor packet's bytes
# ---------------------------------------------------------------------------------------------

def test_hand_built_sensor_packet_is_896_bytes_with_the_fact_sheet_layout() -> None:
    """The hand-built packet has §3's size, header and first entries (a check of the builder itself)."""
    data = build_sensor_packet(sensor_values())
    assert len(data) == SENSOR_BYTES
    assert data[0] == 0x8D
    assert data[1:13] == b"\xabRobotConfig"
    assert data[13] == 0x94 and data[14:35] == b"\xb4P0000073A07S94700012"
    position = data.index(b"\xa8Position")
    assert data[position + 9:position + 12] == b"\xdc\x00\x19"
    assert data[position + 12] == 0xCA
    assert data[-35:-25] == b"\xa6Status\xdc\x00\x19"
    assert list(data[-25:]) == [i % 4 for i in range(25)]


def test_encode_sensor_packet_matches_the_hand_built_bytes() -> None:
    """encode_sensor_packet writes byte for byte what §3 describes, in HU-old's key order."""
    values = sensor_values()
    assert encode_sensor_packet(sensor_packet_object(values)) == build_sensor_packet(values)


@pytest.mark.parametrize("seed", [3, 11])
def test_encode_sensor_packet_with_a_key_order_matches_the_hand_built_bytes(seed: int) -> None:
    """A shuffled key_order gives the hand-built bytes of that order, still 896 bytes."""
    values = sensor_values()
    order = [HU_OLD_ORDER[i] for i in np.random.default_rng(seed).permutation(len(HU_OLD_ORDER))]
    data = encode_sensor_packet(sensor_packet_object(values), key_order=order)
    assert data == build_sensor_packet(values, order)
    assert len(data) == SENSOR_BYTES


def test_encode_sensor_packet_refuses_non_finite_position_and_a_bad_key_order() -> None:
    """A NaN position or a key_order that is not a permutation of the 13 keys is a ProtocolError."""
    values = sensor_values()
    values["Position"][4] = math.nan
    with pytest.raises(ProtocolError):
        encode_sensor_packet(sensor_packet_object(values))
    with pytest.raises(ProtocolError):
        encode_sensor_packet(sensor_packet_object(sensor_values()), key_order=list(HU_OLD_ORDER[:-1]))


# ---------------------------------------------------------------------------------------------
# 2. Decoding hand-built sensor packets
# ---------------------------------------------------------------------------------------------

def key_orders() -> list[tuple[str, ...]]:
    """HU-old's order, reversed, and two seeded random permutations."""
    rng = np.random.default_rng(2024)
    shuffled = [tuple(HU_OLD_ORDER[i] for i in rng.permutation(len(HU_OLD_ORDER))) for _ in range(2)]
    return [HU_OLD_ORDER, tuple(reversed(HU_OLD_ORDER)), *shuffled]


@pytest.mark.parametrize("order", key_orders(), ids=["hu-old", "reversed", "random-1", "random-2"])
def test_decode_sensor_packet_reads_every_field_by_name(order: tuple[str, ...]) -> None:
    """Both msgpack.unpackb + decode_sensor_packet and PacketStream.feed give every field, whatever the key order."""
    values = sensor_values()
    data = build_sensor_packet(values, order)
    assert_sensor_fields(decode_sensor_packet(msgpack.unpackb(data, raw=False)), values)
    objects = PacketStream().feed(data)
    assert len(objects) == 1
    assert_sensor_fields(decode_sensor_packet(objects[0]), values)


def test_decode_sensor_packet_ignores_an_unknown_key() -> None:
    """A 14th, unknown key is ignored and the 13 known ones still decode."""
    values = sensor_values()
    items = [(key, values[key]) for key in HU_OLD_ORDER]
    items.insert(6, ("Magnetometer", [0.25, 0.5, 0.75]))
    data = build_map(items)
    assert data[0] == 0x8E
    assert_sensor_fields(decode_sensor_packet(msgpack.unpackb(data, raw=False)), values)


def test_decode_sensor_packet_leaves_an_absent_optional_key_unknown() -> None:
    """Without Sonar and Battery, those read NaN and the rest decodes."""
    values = sensor_values()
    data = build_map([(key, values[key]) for key in HU_OLD_ORDER if key not in ("Sonar", "Battery")])
    packet = decode_sensor_packet(msgpack.unpackb(data, raw=False))
    assert np.isnan(packet.sonar_m).all() and packet.sonar_m.shape == (2,)
    assert np.isnan(packet.battery).all() and packet.battery.shape == (4,)
    assert_array_equal(packet.position_rad, values["Position"])
    assert_array_equal(packet.touch, values["Touch"])


@pytest.mark.parametrize("missing", REQUIRED_KEYS)
def test_decode_sensor_packet_refuses_a_missing_required_key(missing: str) -> None:
    """A packet without one of the required keys is a ProtocolError."""
    values = sensor_values()
    data = build_map([(key, values[key]) for key in HU_OLD_ORDER if key != missing])
    with pytest.raises(ProtocolError, match=missing):
        decode_sensor_packet(msgpack.unpackb(data, raw=False))


@pytest.mark.parametrize(("key", "length"), [("Position", 24), ("Position", 26), ("Stiffness", 24), ("FSR", 7),
                                             ("Accelerometer", 2), ("Gyroscope", 4), ("Angles", 3),
                                             ("Temperature", 24), ("Current", 26), ("Battery", 3), ("Sonar", 1),
                                             ("Touch", 13), ("Status", 24)])
def test_decode_sensor_packet_refuses_a_wrong_length(key: str, length: int) -> None:
    """An array of the wrong length, required or optional, is a ProtocolError."""
    values = sensor_values()
    filler = 0 if key == "Status" else 0.5
    values[key] = (values[key] + [filler] * length)[:length]
    data = build_sensor_packet(values)
    with pytest.raises(ProtocolError, match=key):
        decode_sensor_packet(msgpack.unpackb(data, raw=False))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_decode_sensor_packet_refuses_a_non_finite_position(bad: float) -> None:
    """A NaN or infinite Position (float32 on the wire) is a ProtocolError, from bytes and from the stream."""
    values = sensor_values()
    values["Position"][9] = bad
    data = build_sensor_packet(values)
    assert len(data) == SENSOR_BYTES
    with pytest.raises(ProtocolError, match="Position"):
        decode_sensor_packet(msgpack.unpackb(data, raw=False))
    (obj,) = PacketStream().feed(data)
    with pytest.raises(ProtocolError, match="Position"):
        decode_sensor_packet(obj)


def test_decode_sensor_packet_refuses_strings_for_numbers() -> None:
    """A Position of strings ("0.5") is not 25 numbers: a ProtocolError, not a silent conversion."""
    values = sensor_values()
    values["Position"] = ["0.5"] * 25
    with pytest.raises(ProtocolError, match="Position"):
        decode_sensor_packet(msgpack.unpackb(build_sensor_packet(values), raw=False))


def test_decode_sensor_packet_refuses_a_non_integer_status() -> None:
    """Status is 25 integers (§4, positive fixint); 2.5 is a ProtocolError, not truncated to 2."""
    values = sensor_values()
    values["Status"] = [2.5] * 25
    with pytest.raises(ProtocolError, match="Status"):
        decode_sensor_packet(msgpack.unpackb(build_sensor_packet(values), raw=False))


def test_decode_sensor_packet_refuses_what_is_not_a_map() -> None:
    """A top-level array is not a sensor packet."""
    with pytest.raises(ProtocolError):
        decode_sensor_packet(msgpack.unpackb(entry("Position", [0.5] * 25)[9:], raw=False))


# ---------------------------------------------------------------------------------------------
# 3. Actuator packets
# ---------------------------------------------------------------------------------------------

def actuator_values() -> dict[str, list[Any]]:
    """Positions, stiffnesses and all 8 LED arrays, exact in float32 and within [0, 1] where required."""
    values: dict[str, list[Any]] = {
        "Position": [(12 - i) / 16 for i in range(25)],
        "Stiffness": [(i % 9) / 8 for i in range(25)],
    }
    for n, (key, length) in enumerate(LED_LENGTHS.items()):
        values[key] = [((i + n) % 5) / 4 for i in range(length)]
    return values


def actuator_packet_object(values: dict[str, list[Any]], sonar: tuple[bool, bool] = (True, True)) -> ActuatorPacket:
    """The values as the module's :class:`ActuatorPacket`."""
    leds = {key: np.array(values[key]) for key in LED_LENGTHS if key in values}
    return ActuatorPacket(position_rad=np.array(values["Position"]), stiffness=np.array(values["Stiffness"]),
                          leds=leds, sonar=sonar)


def test_full_actuator_packet_is_786_bytes_of_float32_array16_and_booleans() -> None:
    """All 11 keys: 786 bytes (§3), each key's exact bytes present, and only LoLA's types on the wire."""
    values = actuator_values()
    data = encode_actuator_packet(actuator_packet_object(values, sonar=(True, False)))
    assert len(data) == FULL_ACTUATOR_BYTES
    assert data[0] == 0x8B
    for key, array in values.items():
        section = entry(key, array)
        assert data.count(section) == 1, key
    assert entry("Position", values["Position"])[9:13] == b"\xdc\x00\x19\xca"
    assert data.count(b"\xa8Position\xdc\x00\x19\xca") == 1
    assert data.count(b"\xa9Stiffness\xdc\x00\x19\xca") == 1
    assert data.count(b"\xa4LEye\xdc\x00\x18\xca") == 1 and data.count(b"\xa4REye\xdc\x00\x18\xca") == 1
    assert data.count(b"\xa5Sonar\x92\xc3\xc2") == 1
    parsed = parse_strict_packet(data)
    assert set(parsed) == {"Position", "Stiffness", "Sonar", *LED_LENGTHS}
    for key, array in values.items():
        assert parsed[key] == array, key
    assert parsed["Sonar"] == [True, False]


def test_actuator_packet_without_leds_holds_exactly_position_stiffness_sonar() -> None:
    """No LEDs: a 3-entry map of Position, Stiffness and Sonar [true, true], nothing else."""
    values = actuator_values()
    data = encode_actuator_packet(ActuatorPacket(position_rad=np.array(values["Position"]),
                                                 stiffness=np.array(values["Stiffness"])))
    assert data[0] == 0x83
    parsed = parse_strict_packet(data)
    assert set(parsed) == {"Position", "Stiffness", "Sonar"}
    sections = [entry("Position", values["Position"]), entry("Stiffness", values["Stiffness"]),
                b"\xa5Sonar\x92\xc3\xc3"]
    assert len(data) == 1 + sum(len(s) for s in sections)
    assert all(data.count(s) == 1 for s in sections)


def test_actuator_packet_writes_whole_numbers_as_float32() -> None:
    """Positions and stiffnesses of 0 and 1 are still float32 (0xca), never integers."""
    data = encode_actuator_packet(ActuatorPacket(position_rad=np.zeros(25, dtype=int),
                                                 stiffness=np.ones(25, dtype=int)))
    assert data.count(entry("Position", [0.0] * 25)) == 1
    assert data.count(entry("Stiffness", [1.0] * 25)) == 1
    parse_strict_packet(data)


def _with(values: dict[str, list[Any]], key: str, array: list[float]) -> dict[str, list[Any]]:
    changed = dict(values)
    changed[key] = array
    return changed


BAD_ACTUATORS = {
    "nan-position": lambda v: _with(v, "Position", [math.nan] + v["Position"][1:]),
    "inf-position": lambda v: _with(v, "Position", v["Position"][:-1] + [math.inf]),
    "negative-stiffness": lambda v: _with(v, "Stiffness", [-0.125] + v["Stiffness"][1:]),
    "stiffness-above-one": lambda v: _with(v, "Stiffness", v["Stiffness"][:-1] + [1.125]),
    "nan-stiffness": lambda v: _with(v, "Stiffness", [math.nan] + v["Stiffness"][1:]),
    "24-positions": lambda v: _with(v, "Position", v["Position"][:24]),
    "26-stiffnesses": lambda v: _with(v, "Stiffness", v["Stiffness"] + [0.5]),
    "9-lear": lambda v: _with(v, "LEar", v["LEar"][:9]),
    "led-above-one": lambda v: _with(v, "Chest", [0.5, 1.25, 0.5]),
}


@pytest.mark.parametrize("case", list(BAD_ACTUATORS))
def test_encode_actuator_packet_refuses_bad_values(case: str) -> None:
    """Non-finite positions, stiffness outside [0, 1], wrong lengths and bad LEDs are ProtocolErrors."""
    values = BAD_ACTUATORS[case](actuator_values())
    with pytest.raises(ProtocolError):
        encode_actuator_packet(actuator_packet_object(values))


def test_encode_actuator_packet_refuses_an_unknown_led_key() -> None:
    """An LED key LoLA does not know is a ProtocolError (its strict parser must never see it)."""
    packet = actuator_packet_object(actuator_values())
    packet.leds["Nose"] = np.zeros(3)
    with pytest.raises(ProtocolError, match="Nose"):
        encode_actuator_packet(packet)


def test_actuator_packet_round_trips_through_decode_actuator_packet() -> None:
    """decode_actuator_packet of the encoded bytes gives back every value and the Sonar flags."""
    values = actuator_values()
    decoded = decode_actuator_packet(msgpack.unpackb(encode_actuator_packet(
        actuator_packet_object(values, sonar=(False, True))), raw=False))
    assert_array_equal(decoded.position_rad, values["Position"])
    assert_array_equal(decoded.stiffness, values["Stiffness"])
    assert set(decoded.leds) == set(LED_LENGTHS)
    for key in LED_LENGTHS:
        assert_array_equal(decoded.leds[key], values[key])
    assert decoded.sonar == (False, True)


def test_decode_actuator_packet_of_hand_built_bytes() -> None:
    """A hand-built partial map (Stiffness, LEar, Position, no Sonar) decodes, Sonar defaulting to on."""
    values = actuator_values()
    data = build_map([("Stiffness", values["Stiffness"]), ("LEar", values["LEar"]), ("Position", values["Position"])])
    decoded = decode_actuator_packet(msgpack.unpackb(data, raw=False))
    assert_array_equal(decoded.position_rad, values["Position"])
    assert_array_equal(decoded.stiffness, values["Stiffness"])
    assert list(decoded.leds) == ["LEar"]
    assert_array_equal(decoded.leds["LEar"], values["LEar"])
    assert decoded.sonar == (True, True)
    bad_sonar = build_map([("Position", values["Position"]), ("Stiffness", values["Stiffness"]),
                           ("Sonar", [1.0, 1.0])])
    with pytest.raises(ProtocolError, match="Sonar"):
        decode_actuator_packet(msgpack.unpackb(bad_sonar, raw=False))


# ---------------------------------------------------------------------------------------------
# 4. Framing
# ---------------------------------------------------------------------------------------------

def chosen_offsets(data: bytes) -> dict[str, int]:
    """Split points of a sensor packet: after the header, inside a key, an array16 header and a float, the end."""
    position = data.index(b"\xa8Position")
    current = data.index(b"\xa7Current")
    return {
        "after-header": 1,
        "inside-key": 1 + 5,  # b"\xabRobo|tConfig"
        "inside-array16-header": current + 8 + 1,  # between 0xdc and its length
        "inside-float": position + 9 + 3 + 3 * 5 + 2,  # the middle of Position[3]
        "after-float-marker": position + 9 + 3 + 1,
        "before-last-byte": len(data) - 1,
    }


def test_chosen_offsets_are_where_they_claim() -> None:
    """The split points fall inside what they name (a check of the test's own offsets)."""
    data = build_sensor_packet(sensor_values())
    offsets = chosen_offsets(data)
    assert data[offsets["inside-key"] - 4:offsets["inside-key"]] == b"Robo"
    assert data[offsets["inside-array16-header"] - 1] == 0xDC
    assert data[offsets["inside-float"] - 2] == 0xCA
    assert data[offsets["after-float-marker"] - 1] == 0xCA


def test_stream_joins_a_packet_split_in_two_at_every_byte() -> None:
    """Split in two anywhere (all 895 points): nothing from the first piece, the packet from the second."""
    values = sensor_values()
    data = build_sensor_packet(values)
    for cut in range(1, len(data)):
        stream = PacketStream()
        assert stream.feed(data[:cut]) == [], cut
        objects = stream.feed(data[cut:])
        assert len(objects) == 1, cut
    assert_sensor_fields(decode_sensor_packet(objects[0]), values)


@pytest.mark.parametrize("name", list(chosen_offsets(build_sensor_packet(sensor_values()))))
def test_stream_joins_a_packet_split_in_two_at_a_chosen_offset(name: str) -> None:
    """Split in two at a named offset: the whole packet, every field, comes out of the second feed."""
    values = sensor_values()
    data = build_sensor_packet(values)
    cut = chosen_offsets(data)[name]
    stream = PacketStream()
    assert stream.feed(data[:cut]) == []
    (obj,) = stream.feed(data[cut:])
    assert_sensor_fields(decode_sensor_packet(obj), values)


def test_stream_joins_a_packet_split_in_three_at_every_pair_of_chosen_offsets() -> None:
    """Split in three at every pair of the named offsets: the packet comes out of the third feed only."""
    values = sensor_values()
    data = build_sensor_packet(values)
    cuts = sorted(set(chosen_offsets(data).values()))
    pairs = [(a, b) for a in cuts for b in cuts if a < b]
    assert len(pairs) == 15
    for a, b in pairs:
        stream = PacketStream()
        assert stream.feed(data[:a]) == []
        assert stream.feed(data[a:b]) == []
        (obj,) = stream.feed(data[b:])
        assert_sensor_fields(decode_sensor_packet(obj), values)


def test_stream_fed_one_byte_at_a_time() -> None:
    """Byte by byte, the packet appears with its last byte and not before."""
    data = build_sensor_packet(sensor_values())
    stream = PacketStream()
    outputs = [stream.feed(data[i:i + 1]) for i in range(len(data))]
    assert all(out == [] for out in outputs[:-1])
    assert len(outputs[-1]) == 1


def test_stream_returns_several_packets_of_one_feed_in_order() -> None:
    """Three packets in one feed come out as three, oldest first."""
    shifts = [0.0, 0.125, 0.25]
    data = b"".join(build_sensor_packet(sensor_values(s)) for s in shifts)
    objects = PacketStream().feed(data)
    assert len(objects) == 3
    for obj, shift in zip(objects, shifts, strict=True):
        assert_sensor_fields(decode_sensor_packet(obj), sensor_values(shift))


def test_stream_keeps_a_partial_packet_after_complete_ones() -> None:
    """Two packets and a piece of a third: two now, the third once its rest arrives."""
    packets = [build_sensor_packet(sensor_values(s), order) for s, order in
               ((0.0, HU_OLD_ORDER), (0.5, tuple(reversed(HU_OLD_ORDER))), (1.0, HU_OLD_ORDER))]
    stream = PacketStream()
    first = stream.feed(packets[0] + packets[1] + packets[2][:500])
    assert [decode_sensor_packet(o).position_rad[0] for o in first] == [-1.5, -1.0]
    (third,) = stream.feed(packets[2][500:])
    assert_sensor_fields(decode_sensor_packet(third), sensor_values(1.0))


def corrupt_streams() -> dict[str, bytes]:
    """Byte strings that are not MessagePack: 0xc1 alone, in place of a float marker, after a good packet."""
    good = build_sensor_packet(sensor_values())
    position = good.index(b"\xa8Position")
    marker = position + 9 + 3
    return {
        "c1-alone": b"\xc1",
        "c1-for-a-float-marker": good[:marker] + b"\xc1" + good[marker + 1:],
        "c1-for-the-map-header": b"\xc1" + good[1:],
    }


@pytest.mark.parametrize("name", list(corrupt_streams()))
def test_stream_refuses_corrupt_bytes(name: str) -> None:
    """The never-used marker 0xc1 is a ProtocolError, not a silent skip."""
    with pytest.raises(ProtocolError):
        PacketStream().feed(corrupt_streams()[name])


def test_stream_refuses_corrupt_bytes_after_a_good_packet() -> None:
    """A good packet decodes; a later feed of 0xc1 is a ProtocolError."""
    stream = PacketStream()
    assert len(stream.feed(build_sensor_packet(sensor_values()))) == 1
    with pytest.raises(ProtocolError):
        stream.feed(b"\xc1\x00\x00")


# ---------------------------------------------------------------------------------------------
# 5. LolaConnection over a real Unix socket
# ---------------------------------------------------------------------------------------------

@pytest.fixture
def socket_path(tmp_path: Path) -> Iterator[str]:
    """A socket path named like LoLA's, short enough for AF_UNIX (about 107 bytes)."""
    path = tmp_path / "robocup"
    if len(str(path)) < 100:
        yield str(path)
        return
    directory = Path(tempfile.mkdtemp(dir="/tmp"))
    try:
        yield str(directory / "robocup")
    finally:
        (directory / "robocup").unlink(missing_ok=True)
        directory.rmdir()


class FakeLola:
    """A LoLA stand-in: binds a listening Unix socket at ``path`` (after ``delay_s``) and runs ``script`` on the client.

    ``script(conn, lola)`` may set ``lola.written`` and wait for ``lola.done``; errors in the thread are re-raised
    by :meth:`finish`.
    """

    def __init__(self, path: str, script: Callable[[socket.socket, FakeLola], None], delay_s: float = 0.0) -> None:
        self.path, self.script, self.delay_s = path, script, delay_s
        self.written = threading.Event()
        self.done = threading.Event()
        self.errors: list[BaseException] = []
        self.received = b""
        self.marks: dict[str, float] = {}
        self.thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> FakeLola:
        self.thread.start()
        return self

    def _run(self) -> None:
        try:
            time.sleep(self.delay_s)
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as server:
                server.bind(self.path)
                server.listen(1)
                server.settimeout(5.0)
                conn, _ = server.accept()
                with conn:
                    self.script(conn, self)
        except BaseException as error:  # re-raised in the test's thread
            self.errors.append(error)

    def finish(self) -> None:
        self.done.set()
        self.thread.join(5.0)
        assert not self.thread.is_alive()
        if self.errors:
            raise self.errors[0]


def write_then_hold(data: bytes) -> Callable[[socket.socket, FakeLola], None]:
    """A script that writes ``data`` at once and keeps the socket open until the test is done."""
    def script(conn: socket.socket, lola: FakeLola) -> None:
        conn.sendall(data)
        lola.written.set()
        lola.done.wait(5.0)
    return script


def test_receive_newest_skips_to_the_fifth_of_five_queued_packets(socket_path: str) -> None:
    """Five packets queued at once: the newest one, with skipped == 4."""
    shifts = [0.0, 0.125, 0.25, 0.375, 0.5]
    lola = FakeLola(socket_path, write_then_hold(b"".join(build_sensor_packet(sensor_values(s)) for s in shifts)))
    lola.start()
    client = LolaConnection(socket_path, retries=20, retry_delay_s=0.05)
    try:
        client.connect()
        assert lola.written.wait(5.0)
        before = time.monotonic()
        received = client.receive_newest(timeout_s=0.5)
        after = time.monotonic()
    finally:
        client.close()
        lola.finish()
    assert received.skipped == 4
    assert_sensor_fields(received.packet, sensor_values(0.5))
    assert before <= received.arrival_s <= after


def test_receive_newest_drains_a_backlog_larger_than_one_read(socket_path: str) -> None:
    """A backlog of 80 packets (71,680 bytes, more than a 64 KiB read) is drained to the 80th, skipped == 79."""
    count = 80
    data = b"".join(build_sensor_packet(sensor_values(i / 8)) for i in range(count))
    assert len(data) > 65536
    lola = FakeLola(socket_path, write_then_hold(data)).start()
    client = LolaConnection(socket_path, retries=20, retry_delay_s=0.05)
    try:
        client.connect()
        assert lola.written.wait(5.0), "the server could not queue the backlog"
        received = client.receive_newest(timeout_s=0.5)
    finally:
        client.close()
        lola.finish()
    assert received.skipped == count - 1
    assert_sensor_fields(received.packet, sensor_values((count - 1) / 8))


def test_receive_newest_joins_a_packet_written_in_two_parts(socket_path: str) -> None:
    """A packet in two writes 20 ms apart: one packet, skipped == 0, arriving after the second write."""
    values = sensor_values(0.25)
    data = build_sensor_packet(values, tuple(reversed(HU_OLD_ORDER)))

    def script(conn: socket.socket, lola: FakeLola) -> None:
        conn.sendall(data[:400])
        time.sleep(0.02)
        lola.marks["second_write"] = time.monotonic()
        conn.sendall(data[400:])
        lola.done.wait(5.0)

    lola = FakeLola(socket_path, script).start()
    client = LolaConnection(socket_path, retries=20, retry_delay_s=0.05)
    try:
        client.connect()
        received = client.receive_newest(timeout_s=0.5)
    finally:
        client.close()
        lola.finish()
    assert received.skipped == 0
    assert_sensor_fields(received.packet, values)
    assert received.arrival_s >= lola.marks["second_write"]


def test_receive_newest_keeps_a_partial_packet_for_the_next_call(socket_path: str) -> None:
    """A packet plus a piece of the next: the first now, the second (whole) on the next call."""
    first, second = build_sensor_packet(sensor_values(0.0)), build_sensor_packet(sensor_values(1.0))
    rest = threading.Event()

    def script(conn: socket.socket, lola: FakeLola) -> None:
        conn.sendall(first + second[:300])
        lola.written.set()
        rest.wait(5.0)
        conn.sendall(second[300:])
        lola.done.wait(5.0)

    lola = FakeLola(socket_path, script).start()
    client = LolaConnection(socket_path, retries=20, retry_delay_s=0.05)
    try:
        client.connect()
        assert lola.written.wait(5.0)
        one = client.receive_newest(timeout_s=0.5)
        rest.set()
        two = client.receive_newest(timeout_s=0.5)
    finally:
        client.close()
        lola.finish()
    assert one.skipped == 0 and two.skipped == 0
    assert_sensor_fields(one.packet, sensor_values(0.0))
    assert_sensor_fields(two.packet, sensor_values(1.0))


def test_receive_newest_with_zero_timeout_returns_a_queued_packet(socket_path: str) -> None:
    """A packet already waiting in the socket is returned by a zero-timeout poll, not reported as StaleData."""
    values = sensor_values(0.125)
    lola = FakeLola(socket_path, write_then_hold(build_sensor_packet(values))).start()
    client = LolaConnection(socket_path, retries=20, retry_delay_s=0.05)
    try:
        client.connect()
        assert lola.written.wait(5.0)
        received = client.receive_newest(timeout_s=0.0)
    finally:
        client.close()
        lola.finish()
    assert received.skipped == 0
    assert_sensor_fields(received.packet, values)


def test_receive_newest_raises_lola_lost_when_the_server_closes(socket_path: str) -> None:
    """End of stream (LoLA closed the socket) is LolaLost."""
    lola = FakeLola(socket_path, lambda conn, lola: None).start()
    client = LolaConnection(socket_path, retries=20, retry_delay_s=0.05)
    try:
        client.connect()
        with pytest.raises(LolaLost):
            client.receive_newest(timeout_s=0.5)
    finally:
        client.close()
        lola.finish()


def test_receive_newest_raises_stale_data_when_nothing_arrives(socket_path: str) -> None:
    """A silent server: StaleData once the timeout has passed, not before and not much later."""
    lola = FakeLola(socket_path, lambda conn, lola: lola.done.wait(5.0)).start()
    client = LolaConnection(socket_path, retries=20, retry_delay_s=0.05)
    timeout_s = 0.2
    try:
        client.connect()
        start = time.monotonic()
        with pytest.raises(StaleData):
            client.receive_newest(timeout_s=timeout_s)
        elapsed = time.monotonic() - start
    finally:
        client.close()
        lola.finish()
    assert timeout_s <= elapsed < timeout_s + 1.0


def test_connect_retries_until_the_socket_appears(socket_path: str) -> None:
    """A socket bound only after 0.3 s is reached by retrying, and its packet is received."""
    values = sensor_values(0.375)
    lola = FakeLola(socket_path, write_then_hold(build_sensor_packet(values)), delay_s=0.3)
    client = LolaConnection(socket_path, retries=20, retry_delay_s=0.05)
    start = time.monotonic()
    lola.start()
    try:
        client.connect()
        connected_after = time.monotonic() - start
        received = client.receive_newest(timeout_s=1.0)
    finally:
        client.close()
        lola.finish()
    assert connected_after >= 0.3
    assert received.skipped == 0
    assert_sensor_fields(received.packet, values)


def test_connect_to_a_missing_socket_raises_lola_lost(socket_path: str) -> None:
    """Two attempts at a path nobody binds: LolaLost, after waiting between them."""
    client = LolaConnection(socket_path, retries=2, retry_delay_s=0.05)
    start = time.monotonic()
    with pytest.raises(LolaLost):
        client.connect()
    assert time.monotonic() - start >= 0.05
    with pytest.raises(LolaLost):
        client.receive_newest(timeout_s=0.1)


def test_send_delivers_the_actuator_packet_whole(socket_path: str) -> None:
    """LolaConnection.send writes the 786-byte actuator packet, which the server reads back with the strict parser."""
    values = actuator_values()
    data = encode_actuator_packet(actuator_packet_object(values))

    def script(conn: socket.socket, lola: FakeLola) -> None:
        conn.settimeout(5.0)
        while len(lola.received) < FULL_ACTUATOR_BYTES:
            chunk = conn.recv(4096)
            if not chunk:
                break
            lola.received += chunk

    lola = FakeLola(socket_path, script).start()
    client = LolaConnection(socket_path, retries=20, retry_delay_s=0.05)
    try:
        client.connect()
        client.send(data)
        assert client.bytes_sent == FULL_ACTUATOR_BYTES
    finally:
        lola.thread.join(5.0)
        client.close()
        lola.finish()
    assert lola.received == data
    assert parse_strict_packet(lola.received)["Position"] == values["Position"]


# ---------------------------------------------------------------------------------------------
# 6. Mapping (§6, §7 and the accelerometer sign of §4)
# ---------------------------------------------------------------------------------------------

def test_joint_names_follow_the_fact_sheet_table() -> None:
    """LOLA_JOINTS is §6's list, and each LoLA joint sits at §6's NAOqi index of JOINT_NAMES."""
    assert tuple(LOLA_JOINTS) == LOLA_NAMES
    naoqi = [""] * 26
    for lola_index, naoqi_index in enumerate(NAOQI_INDEX_OF_LOLA):
        naoqi[naoqi_index] = LOLA_NAMES[lola_index]
    naoqi[R_HIP_YAW_PITCH_NAOQI] = "RHipYawPitch"
    assert tuple(JOINT_NAMES) == tuple(naoqi)


def test_to_engine_joints_follows_the_table_and_copies_hip_yaw_pitch() -> None:
    """Each LoLA value lands at §6's NAOqi index; RHipYawPitch (14) reads LHipYawPitch; hands at 7 and 25."""
    lola = 100.0 + np.arange(25.0)
    engine = to_engine_joints(lola)
    expected = np.full(26, np.nan)
    expected[list(NAOQI_INDEX_OF_LOLA)] = lola
    expected[R_HIP_YAW_PITCH_NAOQI] = lola[L_HIP_YAW_PITCH_LOLA]
    assert_array_equal(engine, expected)
    assert engine[14] == 107.0 and engine[8] == 107.0
    assert engine[7] == lola[23] and engine[25] == lola[24]


def test_to_lola_joints_follows_the_table_and_inverts_to_engine_joints() -> None:
    """to_lola_joints picks §6's NAOqi indices, and undoes to_engine_joints both ways (equal HipYawPitch)."""
    rng = np.random.default_rng(17)
    engine = rng.uniform(-2.0, 2.0, 26)
    engine[R_HIP_YAW_PITCH_NAOQI] = engine[8]
    lola = to_lola_joints(engine)
    assert_array_equal(lola, engine[list(NAOQI_INDEX_OF_LOLA)])
    assert_array_equal(to_engine_joints(lola), engine)
    other = rng.uniform(-2.0, 2.0, 25)
    assert_array_equal(to_lola_joints(to_engine_joints(other)), other)


def test_to_lola_joints_sends_the_left_hip_yaw_pitch() -> None:
    """When the two HipYawPitch values differ, the LHipYawPitch one drives the shared motor (§6)."""
    engine = np.zeros(26)
    engine[8], engine[R_HIP_YAW_PITCH_NAOQI] = -0.25, 0.5
    lola = to_lola_joints(engine)
    assert lola[L_HIP_YAW_PITCH_LOLA] == -0.25
    assert 0.5 not in lola


def test_joint_mappings_refuse_wrong_shapes() -> None:
    """A 26-vector is not LoLA's and a 25-vector not the engine's."""
    with pytest.raises(ValueError):
        to_engine_joints(np.zeros(26))
    with pytest.raises(ValueError):
        to_lola_joints(np.zeros(25))


def test_sensor_readings_convert_units_feet_and_accelerometer_sign() -> None:
    """FSR kg × g split left/right, accelerometer negated (−9.81 → +9.81), gyro and Angles as they are."""
    values = sensor_values()
    values["Accelerometer"] = [0.25, -0.5, -GRAVITY_MPS2]
    packet = decode_sensor_packet(msgpack.unpackb(build_sensor_packet(values), raw=False))
    readings = sensor_readings(packet, time_s=1.5, gravity_mps2=10.0)
    assert readings.time_s == 1.5
    assert_array_equal(readings.fsr_left_n, [5.0, 6.25, 7.5, 8.75])
    assert_array_equal(readings.fsr_right_n, [10.0, 11.25, 12.5, 13.75])
    float32_g = float(np.float32(GRAVITY_MPS2))
    assert_array_equal(readings.accel_mps2, [-0.25, 0.5, float32_g])
    assert_array_equal(readings.gyro_radps, values["Gyroscope"])
    assert_array_equal(readings.torso_roll_pitch_rad, values["Angles"])
    expected_joints = np.empty(26)
    expected_joints[list(NAOQI_INDEX_OF_LOLA)] = values["Position"]
    expected_joints[R_HIP_YAW_PITCH_NAOQI] = values["Position"][L_HIP_YAW_PITCH_LOLA]
    assert_array_equal(readings.joint_positions_rad, expected_joints)
    default = sensor_readings(packet, time_s=0.0)
    np.testing.assert_allclose(np.r_[default.fsr_left_n, default.fsr_right_n],
                               np.array(values["FSR"]) * GRAVITY_MPS2, rtol=1e-15)


def test_sensor_readings_do_not_share_arrays_with_the_packet() -> None:
    """Changing the readings leaves the packet as decoded."""
    values = sensor_values()
    packet = decode_sensor_packet(msgpack.unpackb(build_sensor_packet(values), raw=False))
    readings = sensor_readings(packet, time_s=0.0)
    readings.gyro_radps[0] = 9.0
    readings.torso_roll_pitch_rad[0] = 9.0
    readings.fsr_left_n[0] = 9.0
    assert_array_equal(packet.gyroscope_radps, values["Gyroscope"])
    assert_array_equal(packet.angles_rad, values["Angles"])
    assert_array_equal(packet.fsr_kg, values["FSR"])


def test_double_side_helpers_invert_sensor_readings() -> None:
    """fsr_kg and lola_accelerometer (what a test double sends) undo the conversions of sensor_readings."""
    left, right = np.array([5.0, 2.5, 0.0, 10.0]), np.array([1.25, 0.0, 7.5, 20.0])
    assert_array_equal(fsr_kg(left, right, gravity_mps2=10.0), [0.5, 0.25, 0.0, 1.0, 0.125, 0.0, 0.75, 2.0])
    assert_array_equal(lola_accelerometer(np.array([0.5, -0.25, 9.75])), [-0.5, 0.25, -9.75])
