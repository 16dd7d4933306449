"""Fuzz the command decoder and the daemon's submit path, without sockets.

    .venv/bin/python bench/fuzz_commands.py              # 10^5 inputs; --count N, --seed S

Every input goes through ``Operations.submit`` (``CommandHandler.admit`` -> ``parse_request``),
queued changes through ``before_tick`` (``CommandHandler.apply``), and the control core ticks
in between with a live state. Inputs are generated from the request models (every command, with
values that are valid, out of range, of the wrong type, huge, non-finite or unicode), then
mutated: extra and duplicated keys, deep nesting, truncation, byte flips, random bytes, invalid
UTF-8, oversize payloads.

A crash is any of: an exception out of submit, before_tick or the core's step; a request
answered not exactly once; a reply that does not encode; an ``internal`` error (a bug caught
by the handler's last line of defence); a non-finite current. Prints the counts, and last the
line ``inputs N crashes C``; exit status 1 if C > 0.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.command_flood import State, Target  # noqa: E402
from rovd.config import load_config  # noqa: E402
from rovd.config.base import deep_merge  # noqa: E402
from rovd.ops.messages import COMMANDS, encode  # noqa: E402
from rovd.ops.operations import Operations  # noqa: E402
from rovd.ops.sdnotify import SdNotifier  # noqa: E402

DOFS = ["x1", "x2", "x3", "x4"]
LAWS = ["PD", "EL", "NL", "AEL", "ANL", "EANL", "εANL", "pid", ""]


# ---- generators --------------------------------------------------------------------------------


def number(r: random.Random) -> Any:
    return r.choice(
        [
            r.uniform(-2, 2),
            r.uniform(0, 1000),
            r.randint(-5, 5),
            10.0 ** r.randint(-320, 308) * r.choice([1, -1]),
            r.choice([0.0, -0.0, 1e-300, 5e-324, 1.7976931348623157e308]),
            r.randint(-(2**70), 2**70),
            r.choice(["NaN", "Infinity", "-Infinity", "1e999", "-1e999"]),  # raw literals
            True,
            "500",
            None,
        ]
    )


def text(r: random.Random) -> str:
    alphabet = 'abcxyz019 _-:."\\/\t\n' + "éΨ̂εü€😀\u0000\u200b\ufeff"
    n = r.choice([0, 1, 5, 20, 70, 300])
    s = "".join(r.choice(alphabet) for _ in range(n))
    if r.random() < 0.05:
        s += "\ud800"  # a lone surrogate: valid JSON escape, not valid UTF-8
    return s


def anything(r: random.Random, depth: int = 0) -> Any:
    k = r.randrange(7 if depth < 4 else 3)
    if k == 0:
        return number(r)
    if k == 1:
        return text(r)
    if k == 2:
        return r.choice([None, True, False])
    if k in (3, 4):
        return [anything(r, depth + 1) for _ in range(r.randrange(6))]
    return {text(r)[:10]: anything(r, depth + 1) for _ in range(r.randrange(5))}


def dofs(r: random.Random) -> Any:
    return r.choice(
        [
            "all",
            r.choice(DOFS),
            ",".join(r.sample(DOFS, r.randint(1, 4))),
            r.sample(DOFS, r.randint(0, 4)),
            "x5",
            ["x1", "x1"],
            anything(r),
        ]
    )


def spec(r: random.Random) -> Any:
    kind = r.choice(["sinusoid", "hold", "move", "spiral", None])
    s: dict[str, Any] = {"kind": kind}
    wild = r.random() < 0.3

    def val() -> Any:
        return number(r) if wild else r.uniform(-3, 3)

    def pos() -> Any:
        v = val()
        return abs(v) if isinstance(v, float) else v

    if kind == "sinusoid":
        s.update(amplitude=pos(), omega=pos())
        if r.random() < 0.5:
            s["offset"] = val()
        if r.random() < 0.5:
            s["phase"] = val()
    elif kind == "hold" and r.random() < 0.7:
        s["setpoint"] = val()
    elif kind == "move":
        s.update(target=val(), v_max=pos(), a_max=pos())
    return s


def request(r: random.Random, session: str) -> dict[str, Any]:
    cmd = r.choice([*COMMANDS, "fly"])
    body: dict[str, Any] = {"cmd": cmd}
    if cmd in ("enable", "disable") and r.random() < 0.8:
        body["dofs"] = dofs(r)
    elif cmd == "estop" and r.random() < 0.5:
        body["reason"] = text(r)
    elif cmd == "controller":
        body.update(dofs=dofs(r), law=r.choice(LAWS))
    elif cmd == "gains":
        body["dof"] = r.choice([*DOFS, "x9"])
        for key in r.sample(["kp", "kd", "eps", "gamma"], r.randint(0, 4)):
            if key == "gamma":
                body[key] = [abs(r.uniform(0, 1e4)) for _ in range(r.choice([3, 4, 4, 5]))]
            else:
                body[key] = r.uniform(0.1, 900) if r.random() < 0.6 else number(r)
    elif cmd == "trajectory":
        body.update(dof=r.choice(DOFS), spec=spec(r))
    elif cmd == "params":
        body["action"] = r.choice(["get", "reset", "set", "save", "load", "burn"])
        if r.random() < 0.6:
            body["dof"] = r.choice(DOFS)
        if r.random() < 0.5:
            body["psi"] = [r.uniform(-10, 2000) for _ in range(4)]
    if r.random() < 0.5:
        body["session"] = session if r.random() < 0.9 else text(r)
        body["seq"] = r.choice([r.randint(1, 50), number(r)])
    if r.random() < 0.2:
        body["client"] = text(r)
    if r.random() < 0.05:
        body[text(r)[:8] or "extra"] = anything(r)
    return body


def dumps(body: dict[str, Any]) -> bytes:
    text_ = json.dumps(body, ensure_ascii=False)
    for lit in ("NaN", "Infinity", "-Infinity", "1e999", "-1e999"):
        text_ = text_.replace(f'"{lit}"', lit)  # raw non-finite literals, not strings
    return text_.encode("utf-8", "surrogatepass")


def mutate(r: random.Random, raw: bytes) -> bytes:
    k = r.randrange(10)
    if k == 0 and raw:  # truncate
        return raw[: r.randrange(len(raw))]
    if k == 1 and raw:  # flip bytes
        b = bytearray(raw)
        for _ in range(r.randint(1, 4)):
            b[r.randrange(len(b))] = r.randrange(256)
        return bytes(b)
    if k == 2:  # a key given twice
        return raw[:-1] + b', "cmd": "estop"}' if raw.endswith(b"}") else raw
    if k == 3:  # deep nesting
        n = r.choice([20, 1000, 5000, 30_000])
        o, c = r.choice([(b"[", b"]"), (b'{"a":', b"}")])
        return b'{"cmd": "status", "x": ' + o * n + b"1" + c * n + b"}"
    if k == 4:
        return bytes(r.randrange(256) for _ in range(r.randrange(64)))
    if k == 5:  # oversize
        return raw[:-1] + b', "pad": "' + b"x" * r.choice([60_000, 70_000]) + b'"}'
    if k == 6:
        return b"[" * r.randrange(20_000)
    if k == 7:  # invalid UTF-8 inside a string
        return raw.replace(b'"cmd"', b'"c\xffmd"', 1)
    if k == 8:
        return json.dumps(anything(r)).encode()
    return raw


def inputs(r: random.Random):
    session = "fuzz-session-1"
    while True:
        raw = dumps(request(r, session))
        yield mutate(r, raw) if r.random() < 0.4 else raw


# ---- the run ---------------------------------------------------------------------------------


def run(count: int, seed: int, quiet: bool = False) -> dict[str, Any]:
    base = load_config(ROOT / "config" / "jhurov.toml")
    cfg = type(base).model_validate(
        deep_merge(
            base.model_dump(),
            {"ops": {"command_endpoint": None, "telemetry_endpoint": None, "max_pending": 64}},
        )
    )
    target = Target(cfg)
    ops = Operations(target, cfg, notifier=SdNotifier(None))
    state = State()
    r = random.Random(seed)
    gen = inputs(r)
    crashes: list[str] = []
    codes: dict[str, int] = {}
    t, n = 0.0, 0
    answered: list[int] = [0]

    def reply(doc: dict[str, Any]) -> None:
        answered[0] += 1
        encode(doc)  # must not raise
        code = "ok" if doc.get("ok") else doc["error"]["code"]
        codes[code] = codes.get(code, 0) + 1
        if code == "internal":
            crashes.append(f"internal: {doc['error']['message']}")

    t0 = time.perf_counter()
    while n < count:
        raw = next(gen)
        n += 1
        before = answered[0] + len(ops.queue)
        try:
            ops.submit(raw, reply)
            if answered[0] + len(ops.queue) != before + 1:
                crashes.append(f"not answered exactly once: {raw[:80]!r}")
            if n % 8 == 0 or len(ops.queue) >= 32:
                while ops.queue:
                    t += 0.01
                    ops.before_tick(state, t)
                t += 0.01
                res = target.core.step(t, 0.01, state)
                if not np.all(np.isfinite(res.currents)):
                    crashes.append("non-finite current")
            if target.core.mode.value == "fault" and r.random() < 0.2:
                target.core.reset()
        except Exception as e:  # counting every escape is the point
            crashes.append(f"{type(e).__name__}: {e} on {raw[:80]!r}")
    elapsed = time.perf_counter() - t0
    out = {"inputs": n, "crashes": len(crashes), "seconds": elapsed, "codes": codes}
    if not quiet:
        for c in crashes[:20]:
            print("CRASH", c)
        print(json.dumps({k: v for k, v in out.items() if k != "inputs"}, sort_keys=True))
        print(f"inputs {n} crashes {len(crashes)}")
    out["examples"] = crashes[:20]
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--count", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=1)
    a = p.parse_args()
    return 1 if run(a.count, a.seed)["crashes"] else 0


if __name__ == "__main__":
    sys.exit(main())
