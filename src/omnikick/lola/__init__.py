"""omnikick on a real NAO V6: LoLA's protocol, the joint and unit mapping, and the control loop.

Library code with no simulator import; ``omnikick lola serve`` (:mod:`omnikick.runs.lola_serve`)
is the simulated robot it is tested against.
"""

from omnikick.lola.mapping import sensor_readings, to_engine_joints, to_lola_joints
from omnikick.lola.protocol import (
    DEFAULT_SOCKET,
    LOLA_CYCLE_S,
    LOLA_JOINTS,
    SENSOR_PACKET_BYTES,
    ActuatorPacket,
    ProtocolError,
    SensorPacket,
    decode_actuator_packet,
    decode_sensor_packet,
    encode_actuator_packet,
    encode_sensor_packet,
)
from omnikick.lola.stream import LolaConnection, LolaLost, PacketStream, StaleData

__all__ = [
    "DEFAULT_SOCKET", "LOLA_CYCLE_S", "LOLA_JOINTS", "SENSOR_PACKET_BYTES", "ActuatorPacket", "LolaConnection",
    "LolaLost", "PacketStream", "ProtocolError", "SensorPacket", "StaleData", "decode_actuator_packet",
    "decode_sensor_packet", "encode_actuator_packet", "encode_sensor_packet", "sensor_readings",
    "to_engine_joints", "to_lola_joints",
]
