"""The Water Linked DVL's wire format, written: the packets and JSON lines the DVL sends, for
the bench's emulator and the tests (HARDWARE_PROTOCOLS §9.1; read back by
:mod:`rovd.drivers.dvl_decode`). ``rovd.drivers.dvl`` re-exports them."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

from .dvl_decode import with_crc


def _cov_text(cov: Sequence[float]) -> str:
    if len(cov) != 9:
        raise ValueError("covariance: 9 numbers (3x3, row-major)")
    return ";".join(f"{float(x):.6g}" for x in cov)


def _reported(v: float, valid: bool) -> float:
    """What the DVL writes in a velocity field: a value without bottom lock is meaningless, and
    a NaN is not writable, so an invalid one is written 0 (the decoder ignores it)."""
    if valid and not math.isfinite(v):
        raise ValueError("a valid velocity must be finite")
    return float(v) if math.isfinite(v) else 0.0


def encode_wrz(
    vx: float,
    vy: float,
    vz: float,
    valid: bool,
    altitude: float,
    fom: float,
    cov: Sequence[float],
    tov_us: int,
    tot_us: int,
    time_ms: float,
    status: int = 0,
) -> bytes:
    """One ``wrz`` velocity report with its CRC and LF: velocities [m/s] (to 0.1 mm/s),
    ``valid`` (bottom lock), altitude [m], figure of merit [m/s], covariance 9 numbers
    [m²/s²], time of validity / transmission [µs], ms since the last report, status."""
    v = [_reported(x, valid) for x in (vx, vy, vz)]
    body = (
        f"wrz,{v[0]:.4f},{v[1]:.4f},{v[2]:.4f},{'y' if valid else 'n'},{altitude:.2f},"
        f"{fom:.4f},{_cov_text(cov)},{int(tov_us)},{int(tot_us)},{time_ms:.2f},{int(status)}"
    )
    return with_crc(body)


def encode_wrx(
    vx: float,
    vy: float,
    vz: float,
    valid: bool,
    altitude: float,
    fom: float,
    time_ms: float = 0.0,
    status: int = 0,
) -> bytes:
    """One deprecated ``wrx,time,vx,vy,vz,fom,altitude,valid,status`` report with CRC and LF."""
    v = [_reported(x, valid) for x in (vx, vy, vz)]
    body = (
        f"wrx,{time_ms:.2f},{v[0]:.4f},{v[1]:.4f},{v[2]:.4f},{fom:.4f},{altitude:.2f},"
        f"{'y' if valid else 'n'},{int(status)}"
    )
    return with_crc(body)


def encode_wrp(
    time_stamp: float,
    x: float,
    y: float,
    z: float,
    pos_std: float,
    roll_deg: float,
    pitch_deg: float,
    yaw_deg: float,
    status: int = 0,
) -> bytes:
    """One ``wrp`` dead-reckoning report with CRC and LF: time stamp [s], NED position [m] (to
    1 mm), its standard deviation [m], roll, pitch, yaw [deg] (to 0.01°), status."""
    body = (
        f"wrp,{time_stamp:.3f},{x:.3f},{y:.3f},{z:.3f},{pos_std:.3f},"
        f"{roll_deg:.2f},{pitch_deg:.2f},{yaw_deg:.2f},{int(status)}"
    )
    return with_crc(body)


def encode_json_velocity(
    vx: float,
    vy: float,
    vz: float,
    valid: bool,
    altitude: float,
    fom: float,
    cov: Sequence[float],
    tov_us: int,
    tot_us: int,
    time_ms: float,
    status: int = 0,
) -> bytes:
    """One JSON ``"type": "velocity"`` line as the DVL's TCP stream writes it (covariance as
    a 3×3 list, no transducers)."""
    _cov_text(cov)
    c = [float(x) for x in cov]
    v = [_reported(x, valid) for x in (vx, vy, vz)]
    obj = {
        "time": float(time_ms),
        "vx": v[0],
        "vy": v[1],
        "vz": v[2],
        "fom": float(fom),
        "covariance": [c[0:3], c[3:6], c[6:9]],
        "altitude": float(altitude),
        "transducers": [],
        "velocity_valid": bool(valid),
        "status": int(status),
        "time_of_validity": int(tov_us),
        "time_of_transmission": int(tot_us),
        "format": "json_v3.1",
        "type": "velocity",
    }
    return json.dumps(obj, allow_nan=False).encode() + b"\n"


def encode_json_position(
    ts: float,
    x: float,
    y: float,
    z: float,
    std: float,
    roll_deg: float,
    pitch_deg: float,
    yaw_deg: float,
    status: int = 0,
) -> bytes:
    """One JSON ``"type": "position_local"`` line (dead reckoning; angles in degrees)."""
    obj = {
        "ts": float(ts),
        "x": float(x),
        "y": float(y),
        "z": float(z),
        "std": float(std),
        "roll": float(roll_deg),
        "pitch": float(pitch_deg),
        "yaw": float(yaw_deg),
        "type": "position_local",
        "status": int(status),
        "format": "json_v3.1",
    }
    return json.dumps(obj, allow_nan=False).encode() + b"\n"
