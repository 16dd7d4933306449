"""Per-tick telemetry on a ZeroMQ PUB socket: one JSON record every ``telemetry_decimation``-th
tick, as one frame ``b"tick " + json`` (subscribe to ``b"tick"``; ``decode`` splits it). One frame
so a subscriber may set ZMQ_CONFLATE and always read the latest record (``rovctl watch`` does).

A record (SI units, radians; per-DOF lists in DOF order x1..x4; NaN and infinities as null):

- ``seq``: tick counter; ``t`` [s]: the tick's time on CLOCK_MONOTONIC (``time.monotonic()``,
  comparable by any process on the same computer); ``wall`` [s]: Unix time when the record was
  built (for a subscriber on another computer); ``mode``, ``reason``; ``enabled`` [bool]
- ``x_d``, ``v_d``: reference position [m | rad] and velocity [m/s | rad/s] (world frame)
- ``x``, ``v``: estimated position (world) and velocity (body); ``valid`` [bool]; ``age`` [s]
- ``dx``, ``dv``: errors as the controller sees them (body frame)
- ``tau``, ``tau_ff``, ``tau_p``, ``tau_d`` [N | N m]: force and its terms (eq. 8-32)
- ``currents`` [A] per thruster; ``saturated`` [bool] per DOF; ``psi``: Ψ̂ per DOF [m, d_q, d_l, b]
- ``stale``: stale sensors; ``lateness_us``, ``compute_us`` [µs], ``missed`` ticks

Sending never blocks: a slow subscriber loses records (ZeroMQ's high-water mark, kept small by
the daemon), not the loop; its records' ``t``/``wall`` say how old they are.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from typing import Any

import zmq

from rovd.control.core import TickResult

TOPIC = b"tick"
_PREFIX = TOPIC + b" "


def encode(record: dict[str, Any]) -> bytes:
    """One telemetry message: topic, a space, the JSON record."""
    return _PREFIX + json.dumps(record, separators=(",", ":"), allow_nan=False).encode()


def decode(message: bytes) -> dict[str, Any]:
    """The record of one telemetry message.

    Raises:
        ValueError: not a telemetry message.
    """
    if not message.startswith(_PREFIX):
        raise ValueError("not a telemetry record (no 'tick ' topic)")
    return json.loads(message[len(_PREFIX) :])


def _floats(a: Any) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in a.tolist()]


def tick_record(
    seq: int,
    res: TickResult,
    state: Any,
    stale: Sequence[str],
    lateness_s: float,
    compute_s: float,
    missed: int,
) -> dict[str, Any]:
    """The telemetry record of one tick (see the module docstring)."""
    out = res.control
    return {
        "seq": seq,
        "t": res.t,
        "wall": time.time(),
        "mode": res.mode.value,
        "reason": res.reason,
        "enabled": res.enabled.tolist(),
        "x_d": _floats(res.x_d),
        "v_d": _floats(res.v_d),
        "x": _floats(state.x),
        "v": _floats(state.v),
        "valid": [bool(v) for v in state.valid],
        "age": _floats(getattr(state, "age", res.x_d * math.nan)),
        "dx": _floats(out.dx),
        "dv": _floats(out.dv),
        "tau": _floats(res.tau),
        "tau_ff": _floats(out.tau_ff),
        "tau_p": _floats(out.tau_p),
        "tau_d": _floats(out.tau_d),
        "currents": _floats(res.currents),
        "saturated": res.saturated.tolist(),
        "psi": [_floats(p) for p in res.psi],
        "stale": list(stale),
        "lateness_us": lateness_s * 1e6,
        "compute_us": compute_s * 1e6,
        "missed": missed,
    }


class TelemetryPublisher:
    """A PUB socket bound to ``endpoint``; ``publish`` every ``decimation``-th call."""

    def __init__(self, sock: zmq.Socket, decimation: int = 1):
        self.sock = sock
        self.decimation = decimation
        self.count = 0
        self.sent = 0
        self.dropped = 0

    def due(self) -> bool:
        """Count one tick; True if this tick's record should be built and published."""
        self.count += 1
        return self.count % self.decimation == 0

    def publish(self, record: dict[str, Any]) -> None:
        data = encode(record)
        try:
            self.sock.send(data, flags=zmq.NOBLOCK)
            self.sent += 1
        except zmq.Again:
            self.dropped += 1
