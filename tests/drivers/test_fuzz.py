"""Property tests of the four decoders: garbage, truncation, corruption, arbitrary chunking.

Properties, for every driver: no exception escapes ``feed`` (and the decoder's catch-all never
fires: ``internal`` stays 0); accepted values are finite; a valid frame after garbage is always
recovered; truncated frames and frames with a corrupted byte are never accepted where the
protocol has a checksum (NMEA XOR, LN-200 CRC); buffers stay capped.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rovd.drivers import kvh, ln200, paro, sharps
from rovd.drivers.serial_base import SerialSensorDriver

Frame = tuple[bytes, dict[str, float]]


@dataclass(frozen=True)
class Spec:
    name: str
    make: Callable[[], SerialSensorDriver]
    frame: st.SearchStrategy[Frame]  # any valid frame and the values it must decode to
    checked: st.SearchStrategy[Frame]  # valid frames whose integrity the protocol can check
    line: bool  # line protocol (garbage for recovery tests then excludes CR/LF)
    checksummed: bool
    tol: float


def _sharps_frame() -> st.SearchStrategy[Frame]:
    xy = st.floats(-5000, 5000, allow_nan=False)
    z = st.floats(0, 5000, allow_nan=False)

    def build(x: float, y: float, zz: float) -> Frame:
        return sharps.encode_psimssb(x, y, zz), {"x": x, "y": y, "z": zz}

    return st.builds(build, xy, xy, z)


def _paro_frame() -> st.SearchStrategy[Frame]:
    def build(p: float) -> Frame:
        return paro.encode_reply(p), {"pressure": p}

    return st.builds(build, st.floats(101_325.0, 101_325.0 + 9806.65 * 900, allow_nan=False))


_ang = st.floats(-math.pi, math.pi, allow_nan=False)


def _kvh_hdt() -> st.SearchStrategy[Frame]:
    return st.builds(lambda h: (kvh.encode_hdt(h), {"heading": h % (2 * math.pi)}), _ang)


def _kvh_frame() -> st.SearchStrategy[Frame]:
    att = st.builds(
        lambda p, r, h: (
            kvh.encode_attitude(p, r, h),
            {"pitch": p, "roll": r, "heading": h % (2 * math.pi)},
        ),
        st.floats(-1.5, 1.5),
        _ang,
        _ang,
    )
    return st.one_of(_kvh_hdt(), att)


def _ln200_frame() -> st.SearchStrategy[Frame]:
    counts = st.integers(-(2**31), 2**31 - 1)

    def build(cx: int, cy: int, cz: int, seq: int) -> Frame:
        s = ln200.GYRO_SCALE
        f = ln200.encode_frame((cx * s, cy * s, cz * s), seq=seq)
        return f, {"dtheta_z": cz * s}

    # only dtheta_z is compared; lists of frames take distinct sequence numbers (_frames): the
    # driver refuses a frame that repeats the previous one's
    return st.builds(build, counts, counts, counts, st.integers(0, 65535))


def _angle_close(a: float, b: float, tol: float) -> bool:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi) <= tol


# The rate gates of the checksum-less protocols are off here: these frames jump at random.
# test_truncated_lines_never_yield_wild_values below runs them on a plausible trajectory.
SPECS = [
    Spec("sharps", lambda: sharps.SharpsDriver("loop://"), _sharps_frame(), _sharps_frame(),
         True, True, 6e-4),
    Spec("paro", lambda: paro.ParoDriver("loop://", max_depth_rate_m_s=None), _paro_frame(),
         _paro_frame(), True, False, 0.006),
    Spec("kvh", lambda: kvh.KvhDriver("loop://", max_turn_rate=None), _kvh_frame(), _kvh_hdt(),
         True, True, math.radians(0.051)),
    Spec("ln200", lambda: ln200.Ln200Driver("loop://", max_bridge_frames=0), _ln200_frame(),
         _ln200_frame(), False, True, 0.0),
]  # fmt: skip
IDS = [s.name for s in SPECS]
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _frames(spec: Spec, **kw: int) -> st.SearchStrategy[list[Frame]]:
    """Lists of valid frames; LN-200 frames with distinct sequence numbers (bytes 4-5)."""
    key = (lambda fv: fv[0][4:6]) if spec.name == "ln200" else None
    return st.lists(spec.frame, unique_by=key, **kw)


def _chunks(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts})
    out, prev = [], 0
    for p in [*points, len(data)]:
        out.append(data[prev:p])
        prev = p
    return out


def _feed_all(d: SerialSensorDriver, data: bytes, cuts: list[int]) -> list:
    out = []
    for i, chunk in enumerate(_chunks(data, cuts)):
        out += d.feed(chunk, float(i))
    return out


def _matches(spec: Spec, got: dict[str, float], want: dict[str, float]) -> bool:
    for k, v in want.items():
        if k not in got:
            return False
        if k in ("heading", "roll", "pitch"):
            if not _angle_close(got[k], v, spec.tol):
                return False
        elif not math.isclose(got[k], v, rel_tol=0, abs_tol=spec.tol):
            return False
    return True


def _garbage(line: bool) -> st.SearchStrategy[bytes]:
    if not line:
        return st.binary(max_size=80)
    return st.binary(max_size=80).map(lambda b: b.replace(b"\r", b"").replace(b"\n", b""))


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
@FUZZ
@given(data=st.binary(max_size=2000), cuts=st.lists(st.integers(0, 2000), max_size=10))
def test_random_bytes_never_raise(spec: Spec, data: bytes, cuts: list[int]) -> None:
    d = spec.make()
    out = _feed_all(d, data, cuts)
    assert d.health.rejected.get("internal", 0) == 0
    assert d.health.accepted == len(out)
    for m in out:
        assert all(math.isfinite(v) for v in m.values.values())


_TOKENS = st.sampled_from([b"$", b"*", b"%", b"\r", b"\n", b"\r\n", b"\xa5\x4c", b",", b"*0001"])


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
@FUZZ
@given(st.data())
def test_fragment_soup_never_raises(spec: Spec, data: st.DataObject) -> None:
    """Near-valid input: pieces of valid frames, start tokens, terminators and noise."""
    piece = st.one_of(
        st.binary(max_size=40),
        _TOKENS,
        spec.frame.map(lambda fv: fv[0]),
        st.tuples(spec.frame, st.integers(0, 80)).map(lambda p: p[0][0][: p[1]]),
        st.tuples(spec.frame, st.integers(0, 80)).map(lambda p: p[0][0][p[1] :]),
    )
    stream = b"".join(data.draw(st.lists(piece, max_size=30)))
    d = spec.make()
    out = _feed_all(d, stream, data.draw(st.lists(st.integers(0, 5000), max_size=10)))
    assert d.health.rejected.get("internal", 0) == 0
    assert d.health.accepted == len(out)
    for m in out:
        assert all(math.isfinite(v) for v in m.values.values())


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
@FUZZ
@given(st.data())
def test_valid_frames_after_garbage_all_recovered(spec: Spec, data: st.DataObject) -> None:
    frames = data.draw(_frames(spec, min_size=1, max_size=8))
    junk = data.draw(st.lists(_garbage(spec.line), min_size=len(frames), max_size=len(frames)))
    cuts = data.draw(st.lists(st.integers(0, 5000), max_size=12))
    stream = b"".join(g + f for g, (f, _) in zip(junk, frames, strict=True))
    d = spec.make()
    out = _feed_all(d, stream, cuts)
    assert d.health.rejected.get("internal", 0) == 0
    assert len(out) == len(frames)
    for m, (_, want) in zip(out, frames, strict=True):
        assert _matches(spec, m.values, want), (m.values, want)


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
@FUZZ
@given(st.data())
def test_truncated_frames_never_accepted(spec: Spec, data: st.DataObject) -> None:
    frames = data.draw(_frames(spec, min_size=2, max_size=8))
    keep = data.draw(st.lists(st.booleans(), min_size=len(frames), max_size=len(frames)))
    stream, want = b"", []
    for (f, values), whole in zip(frames, keep, strict=True):
        if whole:
            stream += f
            want.append(values)
        else:  # lose the tail of the frame; the next frame's bytes follow directly
            stream += f[: data.draw(st.integers(1, len(f) - 3))]
    d = spec.make()
    out = _feed_all(d, stream, data.draw(st.lists(st.integers(0, 5000), max_size=8)))
    assert len(out) == len(want)
    for m, v in zip(out, want, strict=True):
        assert _matches(spec, m.values, v)


CHECKED = [s for s in SPECS if s.checksummed]


@pytest.mark.parametrize("spec", CHECKED, ids=[s.name for s in CHECKED])
@FUZZ
@given(st.data())
def test_truncated_then_terminated_refused(spec: Spec, data: st.DataObject) -> None:
    (f, _), (g, want) = data.draw(spec.checked), data.draw(spec.checked)
    cut = f[: data.draw(st.integers(1, len(f) - 3))]
    tail = b"\r\n" if spec.line else b""
    d = spec.make()
    out = _feed_all(d, cut + tail + g, data.draw(st.lists(st.integers(0, 500), max_size=4)))
    assert len(out) == 1 and _matches(spec, out[0].values, want)


@pytest.mark.parametrize("spec", CHECKED, ids=[s.name for s in CHECKED])
@FUZZ
@given(st.data())
def test_corrupted_byte_refused(spec: Spec, data: st.DataObject) -> None:
    (f, _), (g, want) = data.draw(spec.checked), data.draw(spec.checked)
    if spec.line:  # inside the checksummed body: between '$' and '*'
        lo, hi = 1, f.rindex(b"*") - 1
    else:
        lo, hi = 0, len(f) - 1
    i = data.draw(st.integers(lo, hi))
    new = data.draw(st.integers(0, 255).filter(lambda b: b != f[i]))
    bad = f[:i] + bytes([new]) + f[i + 1 :]
    d = spec.make()
    out = _feed_all(d, bad + g, data.draw(st.lists(st.integers(0, 500), max_size=4)))
    assert len(out) == 1 and _matches(spec, out[0].values, want)
    assert d.health.rejected_total >= 1 or d.skipped_bytes > 0


@pytest.mark.parametrize("spec", SPECS, ids=IDS)
def test_buffer_is_capped(spec: Spec) -> None:
    d = spec.make()
    start = {"sharps": b"$", "paro": b"*", "kvh": b"$", "ln200": b"\xa5\x4c"}[spec.name]
    for i in range(200):
        d.feed(start + b"A" * 997, float(i))
    internal = getattr(d, "_framer", None)
    held = len(internal._buf) if internal is not None else len(d._buf)  # type: ignore[attr-defined]
    assert held <= 256
    if spec.line:
        assert d.health.rejected.get("overflow", 0) >= 199


@FUZZ
@given(st.data())
def test_truncated_lines_never_yield_wild_values(data: st.DataObject) -> None:
    """Paroscientific and KVH ``%`` lines have no checksum: a line cut short and terminated
    parses. On a plausible trajectory, with cut lines isolated between whole ones (a burst of
    lost bytes), the rate gate must refuse every cut line that decodes to a wild value; what it
    lets through is within the gate's allowance of the truth. (Several identically cut lines in
    a row can re-seed the gate: without a checksum nothing can tell them from a real jump.)"""
    n = data.draw(st.integers(2, 40))
    depth0 = data.draw(st.floats(0.0, 900.0))
    steps = data.draw(st.lists(st.floats(-0.3, 0.3), min_size=n, max_size=n))
    heads = data.draw(st.lists(st.floats(-0.05, 0.05), min_size=n, max_size=n))
    cut = data.draw(st.lists(st.booleans(), min_size=n, max_size=n))
    cut = [c and i >= 2 and not cut[i - 1] for i, c in enumerate(cut)]  # isolated cuts
    p_drv = paro.ParoDriver("loop://")
    k_drv = kvh.KvhDriver("loop://")
    depth, heading = depth0, 1.0
    for i in range(n):
        t = i / 8.0
        depth += steps[i]
        heading += heads[i]
        p_line = paro.encode_reply(101_325.0 + 1025.0 * 9.80665 * depth)
        k_line = kvh.encode_attitude(0.0, 0.0, heading)
        if cut[i]:
            p_line = p_line[: data.draw(st.integers(1, len(p_line) - 2))] + b"\r\n"
            k_line = k_line[: data.draw(st.integers(1, len(k_line) - 2))] + b"\r\n"
        for m in p_drv.feed(p_line, t):
            assert abs(m.values["depth"] - depth) <= 5.0 * 0.125 + 0.1 + 0.3 + 1e-6
        for m in k_drv.feed(k_line, t):
            assert _angle_close(m.values["heading"], heading, math.radians(60 * 0.125 + 3) + 0.05)
