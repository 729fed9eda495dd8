"""Framing of LoLA's byte stream, and the client's end of the socket.

LoLA writes its maps back to back on a stream socket: a read may end inside a
packet, or hold several. :class:`PacketStream` cuts the bytes into maps and keeps
the remainder for the next read. :class:`LolaConnection` connects (with retries:
LoLA may not be up yet), and :meth:`~LolaConnection.receive_newest` drains the
socket to the newest complete packet, counting the older ones it skips: a client
that fell behind must act on the present, not on a backlog (fact sheet §2, §9.8).
"""

from __future__ import annotations

import os
import select
import socket
import time
from dataclasses import dataclass

import msgpack

from omnikick.lola.protocol import DEFAULT_SOCKET, ProtocolError, SensorPacket, decode_sensor_packet

#: The most a stream may buffer without completing a map [bytes] (a packet is 896).
MAX_BUFFER_BYTES = 1 << 20


class PacketStream:
    """Bytes in, complete MessagePack objects out; a partial object waits for the rest."""

    def __init__(self) -> None:
        self._unpacker = msgpack.Unpacker(raw=False, max_buffer_size=MAX_BUFFER_BYTES, strict_map_key=False)

    def feed(self, data: bytes) -> list[object]:
        """Add ``data`` and return every object it completed, oldest first."""
        try:
            self._unpacker.feed(data)
            return list(self._unpacker)
        except (msgpack.BufferFull, msgpack.FormatError, msgpack.StackError, ValueError) as error:
            detail = f": {error}" if str(error) else ""
            raise ProtocolError(f"corrupt LoLA stream ({type(error).__name__}{detail})") from None


class LolaLost(ProtocolError):
    """The socket closed (LoLA stopped or the hardware failed) or could not be reached."""


class StaleData(ProtocolError):
    """No complete sensor packet arrived within the allowed time."""


@dataclass
class Received:
    """The newest sensor packet of a read, when it arrived, and how many older complete packets were skipped."""

    packet: SensorPacket
    arrival_s: float  # time.monotonic() when its last byte was read
    skipped: int


class LolaConnection:
    """The client's end of LoLA's socket.

    Args:
        path: the socket (LoLA's is ``/tmp/robocup``).
        retries: connection attempts before giving up.
        retry_delay_s: wait between attempts [s].

    """

    def __init__(self, path: str = DEFAULT_SOCKET, retries: int = 50, retry_delay_s: float = 0.1) -> None:
        self.path = path
        self.retries = max(1, int(retries))
        self.retry_delay_s = retry_delay_s
        self._sock: socket.socket | None = None
        self._stream = PacketStream()
        self._closed = False
        self.bytes_sent = 0

    def connect(self) -> None:
        """Connect, trying ``retries`` times; :class:`LolaLost` if LoLA does not answer."""
        last: OSError | None = None
        for attempt in range(self.retries):
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                sock.connect(self.path)
            except OSError as error:
                sock.close()
                last = error
                if attempt + 1 < self.retries:
                    time.sleep(self.retry_delay_s)
                continue
            sock.setblocking(False)
            self._sock = sock
            return
        raise LolaLost(f"cannot connect to LoLA at {self.path} after {self.retries} attempts: "
                       f"{os.strerror(last.errno) if last and last.errno else last}")

    def _socket(self) -> socket.socket:
        if self._sock is None:
            raise LolaLost("not connected to LoLA")
        return self._sock

    def receive_newest(self, timeout_s: float) -> Received:
        """Wait up to ``timeout_s`` for a complete sensor packet; drain the socket; return the newest.

        Raises :class:`LolaLost` at end of stream and :class:`StaleData` when the time is up.
        """
        sock = self._socket()
        if self._closed:
            raise LolaLost("LoLA closed the socket")
        deadline = time.monotonic() + timeout_s
        complete: list[object] = []
        arrival = 0.0
        while True:
            # wait while nothing is complete; once something is, only drain what is already there
            remaining = max(0.0, deadline - time.monotonic()) if not complete else 0.0
            ready, _, _ = select.select([sock], [], [], remaining)
            if not ready:
                if complete:
                    break
                if time.monotonic() >= deadline:
                    raise StaleData(f"no sensor packet from LoLA for {timeout_s * 1000:.0f} ms")
                continue
            try:
                data = sock.recv(65536)
            except BlockingIOError:
                continue
            except OSError as error:
                raise LolaLost(f"LoLA's socket failed: {error}") from None
            if not data:
                if complete:  # the newest packet before the end; the next call reports the end
                    self._closed = True
                    break
                raise LolaLost("LoLA closed the socket")
            objects = self._stream.feed(data)
            if objects:
                complete.extend(objects)
                arrival = time.monotonic()
        return Received(decode_sensor_packet(complete[-1]), arrival, len(complete) - 1)

    def send(self, data: bytes) -> None:
        """Write one actuator packet whole (the socket is non-blocking; a full buffer waits briefly)."""
        sock = self._socket()
        view = memoryview(data)
        deadline = time.monotonic() + 0.05
        while view:
            try:
                sent = sock.send(view)
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise LolaLost("LoLA does not read its socket (send buffer full for 50 ms)") from None
                select.select([], [sock], [], 0.005)
                continue
            except OSError as error:
                raise LolaLost(f"LoLA's socket failed: {error}") from None
            view = view[sent:]
            self.bytes_sent += sent

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None
