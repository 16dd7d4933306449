"""Fuzz the navigation parsers (DVL, USBL GGA, VN-100) through their drivers' ``feed``.

``python -m bench.fuzz_parsers [--n 100000] [--seed 1] [--only dvl,usbl,ahrs] [--json]``

For each driver ``n`` inputs, an equal share of each kind:

* ``random``: random bytes with the protocol's tokens (start bytes, ``*``, ``,``, ``;``, JSON
  punctuation, line ends) sprinkled in;
* ``mutated``: valid frames with bytes flipped, inserted, deleted or duplicated (the checksum
  then refuses almost all of them);
* ``resealed``: the same mutations, then the checksum recomputed, so that the field parsers,
  not the checksum, must refuse them;
* ``truncated``: valid frames cut at a random byte, then followed by more input;
* ``endless``: a start token then 1-20 kB without a line end;
* ``huge``: one number of a valid frame replaced by a huge one (400 digits, ``1e309``,
  ``-1e999``, a 30-digit integer, ``9.9e307``), resealed;
* ``nantext``: one field replaced by ``nan``, ``inf``, ``-inf``, ``NaN``, ``Infinity``, empty
  or a letter, resealed.

Inputs go into long-lived drivers as one stream cut into random chunks (state carries over, as
on a noisy line); every 100 inputs the stream must recover: a line end and valid frames decode
again. Counted as a crash: an exception out of ``feed``, the decoder's catch-all firing
(``internal``), a buffer beyond its cap, no recovery, or an emitted measurement that breaks the
driver's contract: a value that is not finite where the contract allows no NaN (the documented
NaNs: the DVL's velocities when ``valid`` is 0, its ``altitude``, ``latency`` and, from ``wrx``,
variances; the USBL's ``age`` and ``hdop``), an infinity anywhere, a key set other than the
contract's, or a heading outside [0, 2π). ``tests/drivers/test_fuzz_parsers.py`` runs a short
version.
"""

from __future__ import annotations

import logging
import math
import random
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rovd.drivers import ahrs, dvl, usbl
from rovd.drivers.framing import nmea_checksum
from rovd.drivers.measurement import Measurement
from rovd.drivers.serial_base import SerialSensorDriver

from bench import fuzz_campaign as fc
from bench.fuzz_campaign import Result

KINDS = ("random", "mutated", "resealed", "truncated", "endless", "huge", "nantext")
HUGE = (b"9" * 400, b"1e309", b"-1e999", b"123456789012345678901234567890", b"9.9e307", b"1e-400")
NANTEXT = (b"nan", b"inf", b"-inf", b"NaN", b"Infinity", b"", b"y", b"-", b".", b"+")
_NUMBER = re.compile(rb"[+-]?\d+(?:\.\d+)?(?:e[+-]?\d+)?")
_DAY0 = 1_766_361_600.0  # a Unix midnight: the USBL's clock in the fuzz runs


@dataclass
class Target(fc.Target):
    """A campaign target with the checksum sealer and the contract check."""

    seal: Callable[[bytes], bytes]  # recompute the checksum of a (mutated) frame
    check: Callable[[Measurement], str | None]  # a contract violation, or None


# ---- DVL -------------------------------------------------------------------------------------

_DVL_VEL = {"vx", "vy", "vz", "valid", "altitude", "fom", "var_vx", "var_vy", "var_vz"}
_DVL_VEL |= {"latency", "status"}
_DVL_DR = {"dr_x", "dr_y", "dr_z", "dr_std", "dr_roll", "dr_pitch", "dr_yaw", "status"}


def _dvl_frame(r: random.Random, k: int) -> bytes:
    v = [r.uniform(-3, 3) for _ in range(3)]
    valid = r.random() < 0.8
    alt, fom = r.uniform(-1, 100), r.uniform(0, 1)
    cov = [r.uniform(0, 1e-3) for _ in range(9)]
    tov = r.randrange(1, 2**52)
    tot, st = tov + r.randrange(0, 300_000), r.choice((0, 0, 0, 1))
    kind = k % 5
    if kind == 0:
        return dvl.encode_wrz(*v, valid, alt, fom, cov, tov, tot, 100.0, st)
    if kind == 1:
        return dvl.encode_json_velocity(*v, valid, alt, fom, cov, tov, tot, 100.0, st)
    if kind == 2:
        return dvl.encode_wrx(*v, valid, alt, fom, 100.0, st)
    pos = [r.uniform(-500, 500) for _ in range(3)]
    ang = [r.uniform(-180, 180) for _ in range(3)]
    if kind == 3:
        return dvl.encode_wrp(r.uniform(0, 1e5), *pos, r.uniform(0, 5), *ang, st)
    return dvl.encode_json_position(r.uniform(0, 1e5), *pos, r.uniform(0, 5), *ang, st)


def _dvl_seal(frame: bytes) -> bytes:
    body = frame.rstrip(b"\r\n")
    if body.startswith(b"{"):
        return body + b"\n"
    star = body.rfind(b"*")
    body = body if star == -1 else body[:star]
    return body + f"*{dvl.crc8(body):02x}\n".encode()


def _dvl_check(m: Measurement) -> str | None:
    v = m.values
    if set(v) not in (_DVL_VEL, _DVL_DR):
        return f"keys {sorted(v)}"
    nan_ok = {"altitude", "latency", "var_vx", "var_vy", "var_vz"}
    if "valid" in v:
        if v["valid"] not in (0.0, 1.0):
            return f"valid {v['valid']}"
        if v["valid"] == 0.0:
            nan_ok |= {"vx", "vy", "vz"}
            if not all(math.isnan(v[k]) for k in ("vx", "vy", "vz")):
                return "a velocity without bottom lock that is not NaN"
    if v["status"] not in (0.0, 1.0):
        return f"status {v['status']}"
    return _finite(v, nan_ok)


# ---- USBL ------------------------------------------------------------------------------------

_ORIGIN = (59.9, 10.7)


def _usbl_frame(r: random.Random, k: int) -> bytes:
    lat = _ORIGIN[0] + r.uniform(-0.02, 0.02)
    lon = _ORIGIN[1] + r.uniform(-0.04, 0.04)
    utc = r.uniform(0, 86_400) if k % 4 else None
    alt = -r.uniform(0, 500) if k % 3 else None
    hdop = r.uniform(0.5, 5) if k % 2 else None
    sats = r.randrange(0, 13) if k % 5 else None
    talker = r.choice(("GP", "GN", "IN"))
    q = r.choice((1, 1, 2, 4, 5, 6))
    return usbl.encode_gga(lat, lon, utc, q, sats, hdop, alt, talker)


def _nmea_seal(frame: bytes) -> bytes:
    body = frame.rstrip(b"\r\n")
    star = body.rfind(b"*")
    body = (body if star == -1 else body[:star])[1:]
    return b"$" + body + f"*{nmea_checksum(body):02X}\r\n".encode()


def _usbl_check(m: Measurement) -> str | None:
    keys = set(m.values)
    if keys - {"z"} != {"x", "y", "age", "quality", "hdop"}:
        return f"keys {sorted(keys)}"
    if not 1.0 <= m.values["quality"] <= 9.0:
        return f"quality {m.values['quality']}"
    return _finite(m.values, {"age", "hdop"})


# ---- AHRS ------------------------------------------------------------------------------------

_AHRS = {"heading", "pitch", "roll", "rate", "p", "q"}


def _ahrs_frame(r: random.Random, k: int) -> bytes:
    ang = (r.uniform(-180, 180), r.uniform(-90, 90), r.uniform(-180, 180))
    mag = tuple(r.uniform(-1, 1) for _ in range(3))
    acc = tuple(r.uniform(-20, 20) for _ in range(3))
    gyro = tuple(r.uniform(-5, 5) for _ in range(3))
    return ahrs.encode_vnymr(*ang, mag, acc, gyro, crc=k % 4 == 0)


def _ahrs_seal(frame: bytes) -> bytes:
    body = frame.rstrip(b"\r\n")
    star = body.rfind(b"*")
    crc = star != -1 and len(body) - star == 5
    body = (body if star == -1 else body[:star])[1:]
    tail = f"*{ahrs.crc16(body):04X}" if crc else f"*{nmea_checksum(body):02X}"
    return b"$" + body + tail.encode() + b"\r\n"


def _ahrs_check(m: Measurement) -> str | None:
    if set(m.values) != _AHRS:
        return f"keys {sorted(m.values)}"
    if not 0.0 <= m.values["heading"] < 2 * math.pi:
        return f"heading {m.values['heading']}"
    return _finite(m.values, set())


def _finite(values: dict[str, float], nan_ok: set[str]) -> str | None:
    for k, x in values.items():
        if math.isinf(x) or (math.isnan(x) and k not in nan_ok):
            return f"{k} = {x}"
    return None


def _make_usbl() -> usbl.UsblDriver:
    d = usbl.UsblDriver("loop://", origin_lat=_ORIGIN[0], origin_lon=_ORIGIN[1])
    d.utc_of = lambda t: _DAY0 + t
    return d


TARGETS = [
    Target("dvl", lambda: dvl.DvlDriver("loop://"), _dvl_frame,
           (b"w", b"wrz,", b"wrp,", b"{", b"}", b"*", b",", b";", b'"', b":"), dvl.MAX_JSON,
           _dvl_seal, _dvl_check),
    Target("usbl", _make_usbl, _usbl_frame, (b"$", b"$GPGGA,", b"*", b","), usbl.MAX_SENTENCE,
           _nmea_seal, _usbl_check),
    Target("ahrs", lambda: ahrs.AhrsDriver("loop://"), _ahrs_frame,
           (b"$", b"$VNYMR,", b"*", b","), ahrs.MAX_SENTENCE, _ahrs_seal, _ahrs_check),
]  # fmt: skip


# ---- the campaign ----------------------------------------------------------------------------


def _replace_field(r: random.Random, frame: bytes, choices: tuple[bytes, ...]) -> bytes:
    """``frame`` with one of its numbers (or, failing that, one field) replaced."""
    numbers = list(_NUMBER.finditer(frame))
    if not numbers:
        return frame
    m = r.choice(numbers)
    return frame[: m.start()] + r.choice(choices) + frame[m.end() :]


def _input(t: Target, kind: str, r: random.Random, k: int) -> bytes:
    if kind == "random":
        return fc.random_bytes(r, t.tokens, 6)
    if kind == "endless":
        return fc.endless(r, t.tokens[0])
    frame = t.frame(r, k)
    if kind == "mutated":
        return bytes(fc.mutate(r, bytearray(frame)))
    if kind == "resealed":
        return t.seal(bytes(fc.mutate(r, bytearray(frame.rstrip(b"\r\n")))))
    if kind == "truncated":
        return frame[: r.randrange(1, len(frame))]
    body = frame.rstrip(b"\r\n")
    star = body.rfind(b"*") if not body.startswith(b"{") else -1
    head, tail = (body, b"") if star == -1 else (body[:star], body[star:])
    return t.seal(_replace_field(r, head, HUGE if kind == "huge" else NANTEXT) + tail)


def _recovers(t: Target, d: SerialSensorDriver, r: random.Random, k: int, now: float) -> bool:
    out = d.feed(b"\r\n" + b"".join(t.frame(r, k + i) for i in range(4)), now)
    # a truncation that cut only the line end is completed by the leading CR LF: 5 then
    return len(out) >= 4 and all(t.check(m) is None for m in out)


def _inspect(
    t: Target, d: SerialSensorDriver, out: list[Measurement], kind: str, data: bytes, res: Result
) -> None:
    for m in out:
        why = t.check(m)
        if why is not None:
            res.crash(f"{kind}: {why} from {data[:80]!r}")
        res.with_nan += any(math.isnan(x) for x in m.values.values())
    if d.health.rejected.get("internal", 0) or fc.buffer_len(d) > t.cap:
        res.crash(f"{kind}: internal error or buffer beyond its cap after {data[:40]!r}")


def fuzz(t: Target, n: int, seed: int = 1) -> Result:
    """Run ``n`` inputs (an equal share of each kind) through ``t``'s driver."""
    return fc.campaign(t, n, seed, KINDS, _input, _inspect, _recovers)


def main(argv: list[str] | None = None) -> int:
    logging.getLogger("rovd.drivers").setLevel(logging.ERROR)  # a high-temperature warning each
    return fc.main(
        argv,
        prog="python -m bench.fuzz_parsers",
        description=__doc__.split("\n")[0],
        targets=TARGETS,
        fuzz=fuzz,
        width=6,
        with_nan=True,
        select=True,
    )


if __name__ == "__main__":
    sys.exit(main())
