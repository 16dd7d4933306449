"""Per-tick telemetry on a ZeroMQ PUB socket: one JSON record every ``telemetry_decimation``-th
tick, as one frame ``b"tick " + json`` (subscribe to ``b"tick"``; ``decode`` splits it). One frame
so a subscriber may set ZMQ_CONFLATE and always read the latest record (``rovctl watch`` does).

A record (SI units, radians; per-DOF lists in DOF order x1..x4; NaN and infinities as null):

- ``seq``: tick counter; ``t`` [s]: the tick's time on CLOCK_MONOTONIC (``time.monotonic()``,
  comparable by any process on the same computer); ``wall`` [s]: Unix time when the record was
  built (for a subscriber on another computer); ``mode`` (off, active, safe, fault),
  ``reason``; ``enabled`` [bool]; ``safe``: per DOF the safe state's action flying it, or null
- ``x_d``, ``v_d``: reference position [m | rad] and velocity [m/s | rad/s] (world frame)
- ``x``, ``v``: estimated position (world) and velocity (body); ``valid`` [bool]; ``age`` [s]
- ``dx``, ``dv``: errors as the controller sees them (body frame)
- ``tau``, ``tau_ff``, ``tau_p``, ``tau_d`` [N | N m]: force and its terms (eq. 8-32)
- ``currents`` [A] per thruster; ``saturated`` [bool] per DOF; ``psi``: Ψ̂ per DOF [m, d_q, d_l, b]
- ``stale``: stale sensors; ``lateness_us``, ``compute_us`` [µs], ``missed`` ticks
- the estimator's beliefs: ``suspect``: sensor -> why its output is physically impossible;
  ``heading_offset``, ``heading_correction`` [rad]: the gyro-reset offset in x4 and the last
  accepted reset's change of it; ``gyro_resets_refused``; ``gate_refused``,
  ``filter_restarts``: per DOF, fixes the Kalman gate refused and filter restarts so far

Sending never blocks: a slow subscriber loses records (ZeroMQ's high-water mark, kept small by
the daemon), not the loop; its records' ``t``/``wall`` say how old they are.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import zmq

from rovd.control.core import TickResult

TOPIC = b"tick"
_PREFIX = TOPIC + b" "


def encode(record: dict[str, Any]) -> bytes:
    """One telemetry message: topic, a space, the JSON record (NaN and infinities as null)."""
    text = json.dumps(record, separators=(",", ":"))
    # Almost every record is finite: encode once, and only when a non-finite number slipped
    # through (or a text holds the word) take the slow road that nulls them.
    if "NaN" in text or "Infinity" in text:
        text = json.dumps(_finite(record), separators=(",", ":"), allow_nan=False)
    return _PREFIX + text.encode()


def _finite(v: Any) -> Any:
    """``v`` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite(x) for x in v]
    return v


def decode(message: bytes) -> dict[str, Any]:
    """The record of one telemetry message.

    Raises:
        ValueError: not a telemetry message.
    """
    if not message.startswith(_PREFIX):
        raise ValueError("not a telemetry record (no 'tick ' topic)")
    return json.loads(message[len(_PREFIX) :])


def _list(a: Any) -> list:
    return a.tolist() if isinstance(a, np.ndarray) else list(a)


def tick_record(
    seq: int,
    res: TickResult,
    state: Any,
    stale: Sequence[str],
    lateness_s: float,
    compute_s: float,
    missed: int,
    belief: Any = None,
) -> dict[str, Any]:
    """The telemetry record of one tick (see the module docstring); non-finite numbers stay
    floats here and become null in ``encode``. ``belief``: the estimator's ``Belief`` (none:
    nothing suspect, zero counts)."""
    out = res.control
    age = getattr(state, "age", None)
    rec = {
        "seq": seq,
        "t": res.t,
        "wall": time.time(),
        "mode": res.mode.value,
        "reason": res.reason,
        "enabled": _list(res.enabled),
        "safe": list(res.safe),
        "x_d": _list(res.x_d),
        "v_d": _list(res.v_d),
        "x": _list(state.x),
        "v": _list(state.v),
        "valid": [bool(v) for v in _list(state.valid)],
        "age": [math.nan] * len(res.x_d) if age is None else _list(age),
        "dx": _list(out.dx),
        "dv": _list(out.dv),
        "tau": _list(res.tau),
        "tau_ff": _list(out.tau_ff),
        "tau_p": _list(out.tau_p),
        "tau_d": _list(out.tau_d),
        "currents": _list(res.currents),
        "saturated": _list(res.saturated),
        "psi": _list(res.psi),
        "stale": list(stale),
        "lateness_us": lateness_s * 1e6,
        "compute_us": compute_s * 1e6,
        "missed": missed,
    }
    if belief is None:
        n = len(res.x_d)
        rec.update(suspect={}, heading_offset=0.0, heading_correction=0.0)
        rec.update(gyro_resets_refused=0, gate_refused=[0] * n, filter_restarts=[0] * n)
    else:
        rec.update(
            suspect=dict(belief.suspect),
            heading_offset=belief.heading_offset,
            heading_correction=belief.heading_correction,
            gyro_resets_refused=belief.resets_refused,
            gate_refused=list(belief.refused),
            filter_restarts=list(belief.restarts),
        )
    return rec


class TelemetryPublisher:
    """A PUB (or XPUB) socket bound to ``endpoint``; ``publish`` every ``decimation``-th call.

    On an XPUB socket the subscriptions are read as they come, and a tick with no subscriber
    for ``tick`` builds no record at all (a vehicle runs unwatched most of the time; the
    record and its JSON are most of the telemetry's cost). A PUB socket publishes always.
    """

    def __init__(self, sock: zmq.Socket, decimation: int = 1):
        self.sock = sock
        self.decimation = decimation
        self.count = 0
        self.sent = 0
        self.dropped = 0
        self._xpub = sock.type == zmq.XPUB
        self._topics: set[bytes] = set()  # subscribed prefixes (XPUB passes each once)
        self._watched = not self._xpub

    def _poll_subscriptions(self) -> None:
        if not self.sock.getsockopt(zmq.EVENTS) & zmq.POLLIN:
            return  # the usual tick: nothing came, and no zmq.Again raised and caught
        changed = False
        while True:
            try:
                msg = self.sock.recv(zmq.NOBLOCK)
            except zmq.Again:
                break
            if msg[:1] == b"\x01":
                self._topics.add(msg[1:])
            elif msg[:1] == b"\x00":
                self._topics.discard(msg[1:])
            changed = True
        if changed:
            self._watched = any(_PREFIX.startswith(t) for t in self._topics)

    @property
    def watched(self) -> bool:
        """Someone subscribes to the records (always True on a PUB socket)."""
        if self._xpub:
            self._poll_subscriptions()
        return self._watched

    def due(self) -> bool:
        """Count one tick; True if this tick's record should be built and published."""
        self.count += 1
        return self.count % self.decimation == 0 and self.watched

    def publish(self, record: dict[str, Any]) -> None:
        data = encode(record)
        try:
            self.sock.send(data, flags=zmq.NOBLOCK)
            self.sent += 1
        except zmq.Again:
            self.dropped += 1
