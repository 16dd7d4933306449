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

import argparse
import json
import math
import random
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from rovd.drivers import kvh, ln200, paro, sharps
from rovd.drivers.serial_base import SerialSensorDriver

KINDS = ("random", "mutated", "endless", "truncated")


@dataclass
class Target:
    """A driver factory, a valid-frame generator and the protocol's tokens."""

    name: str
    make: Callable[[], SerialSensorDriver]
    frame: Callable[[random.Random, int], bytes]
    tokens: tuple[bytes, ...]
    cap: int  # the decoder's buffer cap [bytes]


def _sharps(r: random.Random, k: int) -> bytes:
    return sharps.encode_psimssb(r.uniform(-50, 50), r.uniform(-50, 50), r.uniform(0, 100))


def _paro(r: random.Random, k: int) -> bytes:
    return paro.encode_reply(101_325.0 + r.uniform(0, 9806.65 * 100))


def _kvh(r: random.Random, k: int) -> bytes:
    h = r.uniform(-math.pi, math.pi)
    return kvh.encode_hdt(h) if k % 2 else kvh.encode_attitude(0.01, -0.02, h)


def _ln200(r: random.Random, k: int) -> bytes:
    return ln200.encode_frame((0.0, 0.0, r.uniform(-0.01, 0.01)), seq=k)


def _buffer_len(d: SerialSensorDriver) -> int:
    framer = getattr(d, "_framer", None)
    if framer is not None:
        return len(framer._buf)
    return len(getattr(d, "_buf", b""))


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
    ends = (b"\r", b"\n", b"\r\n")
    if kind == "random":
        parts = [r.randbytes(r.randint(0, 60)) for _ in range(r.randint(1, 5))]
        sprinkle = [r.choice(t.tokens + ends) for _ in range(r.randint(0, 4))]
        mixed = parts + sprinkle
        r.shuffle(mixed)
        return b"".join(mixed)
    frame = bytearray(t.frame(r, k))
    if kind == "mutated":
        for _ in range(r.randint(1, 4)):
            op = r.randrange(4)
            i = r.randrange(len(frame))
            if op == 0:
                frame[i] ^= 1 << r.randrange(8)
            elif op == 1:
                frame.insert(i, r.randrange(256))
            elif op == 2 and len(frame) > 1:
                del frame[i]
            else:
                frame[i:i] = frame[i : i + r.randint(1, 8)]
        return bytes(frame)
    if kind == "endless":
        body = r.randbytes(r.randint(1000, 20000))
        if t.name != "ln200":  # a line protocol: no terminator anywhere
            body = body.replace(b"\r", b"0").replace(b"\n", b"0")
        return t.tokens[0] + body
    return bytes(frame[: r.randrange(1, len(frame))])  # truncated


@dataclass
class Result:
    inputs: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    crashes: int = 0
    crash_examples: list[str] = field(default_factory=list)
    accepted: int = 0
    rejected: dict[str, int] = field(default_factory=dict)
    recoveries: int = 0
    seconds: float = 0.0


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
    r = random.Random(f"{seed}:{t.name}")
    res = Result()
    d = t.make()
    t0 = time.perf_counter()
    now = 0.0
    seq = 1
    for k in range(n):
        kind = KINDS[k % len(KINDS)]
        res.inputs[kind] += 1
        data = _input(t, kind, r, seq)
        seq += 1
        try:
            cut = sorted(r.randrange(len(data) + 1) for _ in range(r.randint(0, 3)))
            prev = 0
            out = []
            for c in [*cut, len(data)]:
                now += 0.001
                out += d.feed(data[prev:c], now)
                prev = c
        except Exception as e:  # feed must never raise
            res.crashes += 1
            res.crash_examples.append(f"{kind}: {e!r}")
            d = t.make()
            continue
        bad = [m for m in out if not all(math.isfinite(v) for v in m.values.values())]
        if bad or d.health.rejected.get("internal", 0) or _buffer_len(d) > t.cap:
            res.crashes += 1
            res.crash_examples.append(f"{kind}: {data[:40]!r}")
        if k % 100 == 99:
            res.recoveries += 1
            if not _recovers(t, d, r, seq, now):
                res.crashes += 1
                res.crash_examples.append(f"no recovery after {kind}: {data[:40]!r}")
            seq += 8
            _collect(res, d)
            d = t.make()
    _collect(res, d)
    res.seconds = time.perf_counter() - t0
    del res.crash_examples[10:]
    return res


def _collect(res: Result, d: SerialSensorDriver) -> None:
    res.accepted += d.health.accepted
    for k, v in d.health.rejected.items():
        res.rejected[k] = res.rejected.get(k, 0) + v


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m bench.fuzz_serial", description=__doc__.split("\n")[0]
    )
    p.add_argument("--n", type=int, default=100_000, help="inputs per parser")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    results = {t.name: fuzz(t, args.n, args.seed) for t in TARGETS}
    if args.json:
        print(json.dumps({k: v.__dict__ for k, v in results.items()}, indent=2))
    else:
        print(f"{'parser':8} {'inputs':>8} {'crashes':>8} {'accepted':>9} {'recovered':>9} "
              f"{'time [s]':>8}  rejected by reason")  # fmt: skip
        for name, v in results.items():
            rej = ", ".join(f"{k} {c}" for k, c in sorted(v.rejected.items()))
            print(
                f"{name:8} {sum(v.inputs.values()):8d} {v.crashes:8d} {v.accepted:9d} "
                f"{v.recoveries:9d} {v.seconds:8.1f}  {rej}"
            )
            for ex in v.crash_examples:
                print(f"    crash: {ex}")
    return 1 if any(v.crashes for v in results.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
