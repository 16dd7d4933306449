"""The run log's topics: the MCAP log and the live view publish a tick record as these messages.

Every message is JSON, described by JSON Schema (:func:`topic_schemas`), and carries ``t``, the
loop's monotonic time [s], and ``t_utc``, UTC [s since 1970]; its log time is ``t_utc`` in ns:

    /rovd/health     mode, its reason, lateness, compute and send time, sample age, missed ticks
    /rovd/state      per DOF: the estimate x, v; enabled, tracking
    /rovd/reference  per DOF: x_d, v_d
    /rovd/error      per DOF: Δx, Δv as the controller saw them (body frame)
    /rovd/tau        per DOF: τ and its terms τ_ff, τ_p, τ_d (eq. 12-14), saturated
    /rovd/estimates  per DOF: Ψ̂ = m̂, d̂_Q, d̂_L, b̂ (eq. 9)
    /rovd/currents   current_A: thruster name -> commanded current [A]
    /rovd/beliefs    heading_offset, heading_correction [rad]; per DOF: refused, restarts (the
                     Kalman gate's counts); suspect: sensor -> true while its output is
                     physically impossible
    /rovd/pose       foxglove.PoseInFrame of the estimate (frame ``ned``: x north, z down)
    /rovd/events     foxglove.Log: a log line of the daemon (:func:`event_message`)
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from typing import Any

from rovd import DOFS, SENSORS
from rovd.records.tick import TickRecord

PSI_KEYS = ("m_hat", "d_q_hat", "d_l_hat", "b_hat")

# Per-DOF fields of each topic: (json key, TickRecord attribute, JSON type).
_PER_DOF: dict[str, tuple[tuple[str, str, str], ...]] = {
    "/rovd/state": (
        ("x", "x", "number"),
        ("v", "v", "number"),
        ("enabled", "enabled", "boolean"),
        ("tracking", "tracking", "boolean"),
    ),
    "/rovd/reference": (("x_d", "x_d", "number"), ("v_d", "v_d", "number")),
    "/rovd/error": (("dx", "dx", "number"), ("dv", "dv", "number")),
    "/rovd/tau": (
        ("tau", "tau", "number"),
        ("tau_ff", "tau_ff", "number"),
        ("tau_p", "tau_p", "number"),
        ("tau_d", "tau_d", "number"),
        ("saturated", "saturated", "boolean"),
    ),
}
_HEALTH = (
    ("mode", "string"),
    ("reason", "string"),
    ("lateness_us", "number"),
    ("compute_us", "number"),
    ("send_us", "number"),
    ("sample_age_ms", "number"),
    ("missed", "integer"),
)
_NUM = {"type": ["number", "null"]}  # null: NaN or infinite (JSON has neither)
_TIME = {"t": {"type": "number"}, "t_utc": {"type": "number"}}
_STAMP = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
}


def _obj(title: str, props: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": {**_TIME, **props}}


def topic_schemas(names: Sequence[str]) -> dict[str, tuple[str, dict[str, Any]]]:
    """topic -> (schema name, JSON Schema)."""
    out: dict[str, tuple[str, dict[str, Any]]] = {}
    out["/rovd/health"] = (
        "rovd.Health",
        _obj("rovd.Health", {k: _NUM if t == "number" else {"type": t} for k, t in _HEALTH}),
    )
    for topic, fields in _PER_DOF.items():
        per = {
            "type": "object",
            "properties": {k: _NUM if t == "number" else {"type": t} for k, _, t in fields},
        }
        name = "rovd." + topic.rsplit("/", 1)[1].capitalize()
        out[topic] = (name, _obj(name, dict.fromkeys(DOFS, per)))
    per_psi = {"type": "object", "properties": dict.fromkeys(PSI_KEYS, _NUM)}
    out["/rovd/estimates"] = (
        "rovd.Estimates",
        _obj("rovd.Estimates", dict.fromkeys(DOFS, per_psi)),
    )
    out["/rovd/currents"] = (
        "rovd.Currents",
        _obj(
            "rovd.Currents",
            {"current_A": {"type": "object", "properties": dict.fromkeys(names, _NUM)}},
        ),
    )
    counts = {
        "type": "object",
        "properties": {"refused": {"type": "integer"}, "restarts": {"type": "integer"}},
    }
    flags = {"type": "object", "properties": {n: {"type": "boolean"} for n in SENSORS}}
    out["/rovd/beliefs"] = (
        "rovd.Beliefs",
        _obj(
            "rovd.Beliefs",
            {
                "heading_offset": _NUM,
                "heading_correction": _NUM,
                **dict.fromkeys(DOFS, counts),
                "suspect": flags,
            },
        ),
    )
    xyz = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
    quat = {
        "type": "object",
        "properties": {k: {"type": "number"} for k in "xyzw"},
    }
    out["/rovd/pose"] = (
        "foxglove.PoseInFrame",
        _obj(
            "foxglove.PoseInFrame",
            {
                "timestamp": _STAMP,
                "frame_id": {"type": "string"},
                "pose": {
                    "type": "object",
                    "properties": {"position": xyz, "orientation": quat},
                },
            },
        ),
    )
    out["/rovd/events"] = (
        "foxglove.Log",
        _obj(
            "foxglove.Log",
            {
                "timestamp": _STAMP,
                # foxglove.LogLevel: 1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL
                "level": {"type": "integer", "minimum": 0, "maximum": 5},
                "message": {"type": "string"},
                "name": {"type": "string"},
                "file": {"type": "string"},
                "line": {"type": "integer"},
            },
        ),
    )
    return out


def _num(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _stamp(t_utc: float) -> dict[str, int]:
    ns = round(t_utc * 1e9)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _level(levelno: int) -> int:
    """Python logging level -> foxglove.LogLevel."""
    if levelno >= logging.CRITICAL:
        return 5
    if levelno >= logging.ERROR:
        return 4
    if levelno >= logging.WARNING:
        return 3
    return 2 if levelno >= logging.INFO else 1


def tick_messages(rec: TickRecord, names: Sequence[str]) -> list[tuple[str, dict[str, Any]]]:
    """The messages of one tick: ``(topic, body)``."""
    assert rec.t_utc is not None
    base = {"t": rec.t, "t_utc": rec.t_utc}
    out: list[tuple[str, dict[str, Any]]] = [
        (
            "/rovd/health",
            {
                **base,
                "mode": rec.mode,
                "reason": rec.reason,
                "lateness_us": _num(rec.lateness_us),
                "compute_us": _num(rec.compute_us),
                "send_us": _num(rec.send_us),
                "sample_age_ms": _num(rec.sample_age_ms),
                "missed": rec.missed,
            },
        )
    ]
    for topic, fields in _PER_DOF.items():
        body: dict[str, Any] = dict(base)
        for i, d in enumerate(DOFS):
            body[d] = {
                k: (_num(getattr(rec, a)[i]) if t == "number" else getattr(rec, a)[i])
                for k, a, t in fields
            }
        out.append((topic, body))
    est: dict[str, Any] = dict(base)
    for i, d in enumerate(DOFS):
        est[d] = {k: _num(p) for k, p in zip(PSI_KEYS, rec.psi[i], strict=True)}
    out.append(("/rovd/estimates", est))
    out.append(
        (
            "/rovd/currents",
            {**base, "current_A": {n: _num(c) for n, c in zip(names, rec.currents, strict=True)}},
        )
    )
    beliefs: dict[str, Any] = {
        **base,
        "heading_offset": _num(rec.heading_offset),
        "heading_correction": _num(rec.heading_correction),
        "suspect": dict(zip(SENSORS, rec.suspect, strict=True)),
    }
    for i, d in enumerate(DOFS):
        beliefs[d] = {"refused": rec.refused[i], "restarts": rec.restarts[i]}
    out.append(("/rovd/beliefs", beliefs))
    x = rec.x
    if all(math.isfinite(a) for a in x):  # a pose panel has no use for an unknown position
        out.append(
            (
                "/rovd/pose",
                {
                    **base,
                    "timestamp": _stamp(rec.t_utc),
                    "frame_id": "ned",
                    "pose": {
                        "position": {"x": x[0], "y": x[1], "z": x[2]},
                        # heading x4 as a rotation about the down axis
                        "orientation": {
                            "x": 0.0,
                            "y": 0.0,
                            "z": math.sin(x[3] / 2),
                            "w": math.cos(x[3] / 2),
                        },
                    },
                },
            )
        )
    return out


def event_message(t: float, t_utc: float, record: logging.LogRecord) -> dict[str, Any]:
    """The ``/rovd/events`` message of a log record at the loop's time ``t`` [s]."""
    return {
        "t": t,
        "t_utc": t_utc,
        "timestamp": _stamp(t_utc),
        "level": _level(record.levelno),
        "message": record.getMessage(),
        "name": record.name,
        "file": record.filename,
        "line": record.lineno,
    }


def encode_message(body: dict[str, Any]) -> bytes:
    """A message's bytes: compact JSON; NaN and infinities are refused (they are null here)."""
    return json.dumps(body, separators=(",", ":"), allow_nan=False).encode()
