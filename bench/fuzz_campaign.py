"""The campaign both serial fuzzers run: the stream loop, the byte mutations, the report and CLI.

``bench/fuzz_serial.py`` (SHARPS, Paroscientific, KVH, LN-200) and ``bench/fuzz_parsers.py``
(DVL, USBL, VN-100) each bring their targets, their input kinds and their checks of what a
driver emitted; what a crash, a recovery and a refusal count is decided here, once.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

from rovd.drivers.measurement import Measurement
from rovd.drivers.serial_base import SerialSensorDriver

LINE_ENDS = (b"\r", b"\n", b"\r\n")
MAX_EXAMPLES = 10  # crash examples kept per parser


@dataclass
class Target:
    """A driver factory, a valid-frame generator and the protocol's tokens."""

    name: str
    make: Callable[[], SerialSensorDriver]
    frame: Callable[[random.Random, int], bytes]
    tokens: tuple[bytes, ...]
    cap: int  # the decoder's buffer cap [bytes]


T = TypeVar("T", bound=Target)


@dataclass
class Result:
    """The counts of one parser's campaign (``with_nan`` only reported where asked for)."""

    inputs: dict[str, int]
    crashes: int = 0
    crash_examples: list[str] = field(default_factory=list)
    accepted: int = 0
    with_nan: int = 0  # accepted measurements carrying a documented NaN
    rejected: dict[str, int] = field(default_factory=dict)
    recoveries: int = 0
    seconds: float = 0.0

    def crash(self, what: str) -> None:
        """Count a crash; keep its description among the first few."""
        self.crashes += 1
        if len(self.crash_examples) < MAX_EXAMPLES:
            self.crash_examples.append(what)


def mutate(r: random.Random, frame: bytearray) -> bytearray:
    """1-4 random byte flips, insertions, deletions or duplications, in place."""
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
    return frame


def random_bytes(r: random.Random, tokens: tuple[bytes, ...], most_tokens: int) -> bytes:
    """Random runs of bytes with up to ``most_tokens`` protocol tokens or line ends among them."""
    parts = [r.randbytes(r.randint(0, 60)) for _ in range(r.randint(1, 5))]
    parts += [r.choice(tokens + LINE_ENDS) for _ in range(r.randint(0, most_tokens))]
    r.shuffle(parts)
    return b"".join(parts)


def endless(r: random.Random, start: bytes, *, lines: bool = True) -> bytes:
    """``start`` then 1-20 kB with no line end (``lines``), or anything (a binary protocol)."""
    body = r.randbytes(r.randint(1000, 20000))
    if lines:
        body = body.replace(b"\r", b"0").replace(b"\n", b"0")
    return start + body


def buffer_len(d: SerialSensorDriver) -> int:
    """How many bytes the driver's decoder holds waiting for a frame's end."""
    framer = getattr(d, "_framer", None)
    if framer is not None:
        return len(framer._buf)
    return len(getattr(d, "_buf", b""))


def campaign(
    t: T,
    n: int,
    seed: int,
    kinds: Sequence[str],
    make_input: Callable[[T, str, random.Random, int], bytes],
    inspect: Callable[[T, SerialSensorDriver, list[Measurement], str, bytes, Result], None],
    recovers: Callable[[T, SerialSensorDriver, random.Random, int, float], bool],
) -> Result:
    """Feed ``n`` inputs (kinds in turn) into ``t``'s driver as one stream cut into chunks.

    Each callback gets ``t`` first: ``make_input`` writes one input of a kind, ``inspect``
    counts the crashes in what it made the driver emit; every 100 inputs ``recovers`` must see
    valid frames decode again, and a fresh driver takes over.
    """
    r = random.Random(f"{seed}:{t.name}")
    res = Result(inputs=dict.fromkeys(kinds, 0))
    d = t.make()
    t0 = time.perf_counter()
    now = 0.0
    seq = 1
    for k in range(n):
        kind = kinds[k % len(kinds)]
        res.inputs[kind] += 1
        data = make_input(t, kind, r, seq)
        seq += 1
        out: list[Measurement] = []
        try:
            cuts = sorted(r.randrange(len(data) + 1) for _ in range(r.randint(0, 3)))
            prev = 0
            for c in [*cuts, len(data)]:
                now += 0.001
                out += d.feed(data[prev:c], now)
                prev = c
        except Exception as e:  # feed must never raise
            res.crash(f"{kind}: {e!r}")
            d = t.make()
            continue
        inspect(t, d, out, kind, data, res)
        if k % 100 == 99:
            res.recoveries += 1
            if not recovers(t, d, r, seq, now):
                res.crash(f"no recovery after {kind}: {data[:40]!r}")
            seq += 8
            _collect(res, d)
            d = t.make()
    _collect(res, d)
    res.seconds = time.perf_counter() - t0
    return res


def _collect(res: Result, d: SerialSensorDriver) -> None:
    res.accepted += d.health.accepted
    for k, v in d.health.rejected.items():
        res.rejected[k] = res.rejected.get(k, 0) + v


def main(
    argv: list[str] | None,
    *,
    prog: str,
    description: str,
    targets: Sequence[Target],
    fuzz: Callable[[Target, int, int], Result],
    width: int,
    with_nan: bool = False,
    select: bool = False,
) -> int:
    """The fuzzers' CLI: run every target (or, with ``select``, those named by ``--only``)."""
    p = argparse.ArgumentParser(prog=prog, description=description)
    p.add_argument("--n", type=int, default=100_000, help="inputs per parser")
    p.add_argument("--seed", type=int, default=1)
    if select:
        p.add_argument("--only", help="comma-separated parsers (default: all)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    names = [t.name for t in targets]
    only = names
    if select:
        only = args.only.split(",") if args.only else names
        unknown = sorted(set(only) - set(names))
        if unknown or args.n < 1:
            p.error(f"unknown parser {unknown}; known: {names}" if unknown else "--n must be >= 1")
    results = {t.name: fuzz(t, args.n, args.seed) for t in targets if t.name in only}
    if args.json:
        drop = () if with_nan else ("with_nan",)
        rows = {
            k: {f: x for f, x in v.__dict__.items() if f not in drop} for k, v in results.items()
        }
        print(json.dumps(rows, indent=2))
    else:
        _table(results, width, with_nan)
    return 1 if any(v.crashes for v in results.values()) else 0


def _table(results: dict[str, Result], width: int, with_nan: bool) -> None:
    nan_head = f" {'with NaN':>9}" if with_nan else ""
    print(f"{'parser':{width}} {'inputs':>8} {'crashes':>8} {'accepted':>9}{nan_head} "
          f"{'recovered':>9} {'time [s]':>8}  rejected by reason")  # fmt: skip
    for name, v in results.items():
        rej = ", ".join(f"{k} {c}" for k, c in sorted(v.rejected.items()))
        nan = f" {v.with_nan:9d}" if with_nan else ""
        print(
            f"{name:{width}} {sum(v.inputs.values()):8d} {v.crashes:8d} {v.accepted:9d}{nan} "
            f"{v.recoveries:9d} {v.seconds:8.1f}  {rej}"
        )
        for ex in v.crash_examples:
            print(f"    crash: {ex}")


def finite(values: dict[str, float]) -> bool:
    """Every value a finite number."""
    return all(math.isfinite(x) for x in values.values())
