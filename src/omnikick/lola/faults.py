"""The LoLA faults a served robot can inject (``omnikick lola serve --fault NAME``).

Each is a pitfall of the fact sheet ``reference/nao/lola.md`` that a client must
survive; :class:`omnikick.runs.lola_serve.LolaRobot` says how each is played.
"""

from __future__ import annotations

#: ``split``: one packet written in two parts; ``backlog``: a burst of stale packets queued at once;
#: ``close``: the socket closed mid-kick; ``late``: the packets stop while the socket stays open;
#: ``alternate-imu``: accelerometer and gyro updated on alternate frames; ``hot``: a joint reports Status 2.
FAULT_NAMES: tuple[str, ...] = ("split", "backlog", "close", "late", "alternate-imu", "hot")
