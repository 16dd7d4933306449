"""Fuzzed streams over a real pseudo-terminal: valid frames between random garbage, written in
random chunk sizes; every valid frame must come out, nothing else, with the rate gates on.

A fixed seed keeps the run repeatable (hypothesis drives the same properties on ``feed`` alone,
in test_fuzz.py); the waits only guard against a hang.
"""

from __future__ import annotations

import asyncio
import math
import random

import pytest
from rovd.drivers.kvh import KvhDriver, encode_attitude, encode_hdt
from rovd.drivers.ln200 import GYRO_SCALE, Ln200Driver, encode_frame
from rovd.drivers.measurement import Measurement
from rovd.drivers.paro import ParoDriver, encode_reply
from rovd.drivers.sharps import SharpsDriver, encode_psimssb

from tests.drivers.pty_helpers import Pty, stop, wait_for

N = 150


def _garbage(rng: random.Random, line: bool) -> bytes:
    g = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 40)))
    return g.replace(b"\r", b"").replace(b"\n", b"") if line else g


def _frames(name: str, rng: random.Random) -> list[tuple[bytes, dict[str, float]]]:
    out = []
    for k in range(N):
        t = k * 0.05
        if name == "sharps":
            x, y, z = 0.5 * math.cos(t), 0.25 * math.sin(t), 3.0 + 0.1 * k
            out.append((encode_psimssb(x, y, z), {"x": x, "y": y, "z": z}))
        elif name == "paro":
            depth = 10.0 + 0.2 * math.sin(t)
            p = 101_325.0 + 1025.0 * 9.80665 * depth
            out.append((encode_reply(p), {"depth": depth}))
        elif name == "kvh":
            h = (1.0 + 0.02 * k) % (2 * math.pi)
            f = encode_hdt(h) if rng.random() < 0.5 else encode_attitude(0.01, -0.02, h)
            out.append((f, {"heading": h}))
        else:
            counts = rng.randrange(-5000, 5000)
            out.append((encode_frame((0, 0, counts * GYRO_SCALE), seq=k), {"dtheta_z": counts}))
    return out


def _close(name: str, got: dict[str, float], want: dict[str, float]) -> bool:
    if name == "ln200":
        return got["dtheta_z"] == want["dtheta_z"] * GYRO_SCALE
    for k, v in want.items():
        tol = math.radians(0.06) if k == "heading" else 1e-3
        d = got[k] - v
        if k == "heading":
            d = (d + math.pi) % (2 * math.pi) - math.pi
        if abs(d) > tol:
            return False
    return True


@pytest.mark.parametrize("name", ["sharps", "paro", "kvh", "ln200"])
def test_fuzzed_stream_over_pty(name: str) -> None:
    rng = random.Random(f"pty-{name}")
    frames = _frames(name, rng)
    stream = b"".join(_garbage(rng, name != "ln200") + f for f, _ in frames)
    cls = {"sharps": SharpsDriver, "paro": ParoDriver, "kvh": KvhDriver, "ln200": Ln200Driver}

    async def main() -> list[Measurement]:
        pty = Pty()
        opts = {"reply_timeout_s": 0.2} if name == "paro" else {}
        driver = cls[name](pty.path, **opts)
        got: list[Measurement] = []
        task = asyncio.create_task(driver.run(got.append))
        try:
            if name == "paro":  # let the start-up exchange finish (no device answers here)
                seen = bytearray()

                def started() -> bool:
                    seen.extend(pty.read())
                    return b"*0100P4\r\n" in seen

                await wait_for(started)
            else:
                await wait_for(lambda: driver.port is not None)
            i = 0
            while i < len(stream):
                n = rng.randrange(1, 200)
                pty.write(stream[i : i + n])
                i += n
                await asyncio.sleep(0)
            await wait_for(lambda: len(got) >= N)
            await asyncio.sleep(0.05)  # nothing extra may follow
            assert driver.health.rejected.get("internal", 0) == 0
            return got
        finally:
            await stop(driver, task)
            pty.close()

    got = asyncio.run(main())
    assert len(got) == N
    for m, (_, w) in zip(got, frames, strict=True):
        assert _close(name, m.values, w), (m.values, w)
