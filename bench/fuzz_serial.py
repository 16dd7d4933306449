"""Fuzz every serial parser through its driver's ``feed``: counts of inputs, crashes, refusals.

``python -m bench.fuzz_serial [--n 100000] [--seed 1] [--json]``

For each driver (SHARPS, Paroscientific, KVH, LN-200) ``n`` inputs, a quarter of each kind:

* ``random``: random bytes (0-300) with the protocol's start and end tokens sprinkled in;
* ``mutated``: valid frames with bytes flipped, inserted, deleted or duplicated;
* ``endless``: a start token then 1-20 kB without a terminator (a line that never ends);
* ``truncated``: valid frames cut at a random byte, then followed by more input.

Inputs go into long-lived drivers as one stream (state carries from one input to the next, as
on a noisy line), cut into random chunks; every 100 inputs the stream is checked to recover: a
terminator and valid frames must decode again. Counted as a crash: an exception out of ``feed``,
the decoder's catch-all firing (``internal``), a non-finite accepted value, a buffer beyond its
cap, or no recovery. The pytest version is ``tests/drivers/test_fuzz_serial.py``.
"""

from __future__ import annotations

import math
import random
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rovd.drivers import kvh, ln200, paro, sharps
from rovd.drivers.measurement import Measurement
from rovd.drivers.serial_base import SerialSensorDriver

from bench import fuzz_campaign as fc
from bench.fuzz_campaign import Result, Target

KINDS = ("random", "mutated", "endless", "truncated")


def _sharps(r: random.Random, k: int) -> bytes:
    return sharps.encode_psimssb(r.uniform(-50, 50), r.uniform(-50, 50), r.uniform(0, 100))


def _paro(r: random.Random, k: int) -> bytes:
    return paro.encode_reply(101_325.0 + r.uniform(0, 9806.65 * 100))


def _kvh(r: random.Random, k: int) -> bytes:
    h = r.uniform(-math.pi, math.pi)
    return kvh.encode_hdt(h) if k % 2 else kvh.encode_attitude(0.01, -0.02, h)


def _ln200(r: random.Random, k: int) -> bytes:
    return ln200.encode_frame((0.0, 0.0, r.uniform(-0.01, 0.01)), seq=k)


TARGETS = [
    Target("sharps", lambda: sharps.SharpsDriver("loop://"), _sharps, (b"$", b"*", b","),
           sharps.MAX_SENTENCE),
    Target("paro", lambda: paro.ParoDriver("loop://"), _paro, (b"*", b"*0001", b"="),
           paro.MAX_LINE),
    Target("kvh", lambda: kvh.KvhDriver("loop://"), _kvh, (b"$", b"%", b"*", b","), kvh.MAX_LINE),
    Target("ln200", lambda: ln200.Ln200Driver("loop://"), _ln200, (ln200.SYNC, b"\x01"),
           2 * ln200.FRAME_LEN),
]  # fmt: skip


def _input(t: Target, kind: str, r: random.Random, k: int) -> bytes:
    if kind == "random":
        return fc.random_bytes(r, t.tokens, 4)
    frame = bytearray(t.frame(r, k))
    if kind == "mutated":
        return bytes(fc.mutate(r, frame))
    if kind == "endless":
        return fc.endless(r, t.tokens[0], lines=t.name != "ln200")
    return bytes(frame[: r.randrange(1, len(frame))])  # truncated


def _inspect(
    t: Target, d: SerialSensorDriver, out: list[Measurement], kind: str, data: bytes, res: Result
) -> None:
    bad = [m for m in out if not fc.finite(m.values)]
    if bad or d.health.rejected.get("internal", 0) or fc.buffer_len(d) > t.cap:
        res.crash(f"{kind}: {data[:40]!r}")


def _recovers(t: Target, d: SerialSensorDriver, r: random.Random, k: int, now: float) -> bool:
    """After whatever came before, a terminator and valid frames decode again."""
    lead = b"\r\n" if t.name != "ln200" else b""
    before = d.health.accepted
    # checksum-less protocols: the rate gate re-seeds on agreeing frames, so repeat one value
    same = t.name in ("paro", "kvh")
    frames = [t.frame(r, k)] * 4 if same else [t.frame(r, k + i) for i in range(4)]
    d.feed(lead + b"".join(frames), now)
    return d.health.accepted > before


def fuzz(t: Target, n: int, seed: int = 1) -> Result:
    """Run ``n`` inputs (a quarter of each kind) through ``t``'s driver."""
    return fc.campaign(t, n, seed, KINDS, _input, _inspect, _recovers)


def main(argv: list[str] | None = None) -> int:
    return fc.main(
        argv,
        prog="python -m bench.fuzz_serial",
        description=__doc__.split("\n")[0],
        targets=TARGETS,
        fuzz=fuzz,
        width=8,
    )


if __name__ == "__main__":
    sys.exit(main())
