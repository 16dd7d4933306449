"""``rovd probe SENSOR``: open one sensor with its configured driver and show what it sends.

For bringing a vehicle up one sensor at a time: readings are printed as they arrive (angles in
degrees for people), then the rate, frames accepted and rejected by reason, and the last values.
``--json`` prints one object instead: ``sensor, port, duration_s, accepted, rejected,
reconnects, skipped_bytes, rate_hz, last`` (``last``: the last measurement's values in SI units
and radians, NaN written null, or null), ``stale`` and ``last_error``. Exit status 0 when at
least one frame was accepted, 1 when none was, 2 on a configuration error.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import time
from typing import Any

from rovd.cli.argtypes import int_range, positive
from rovd.cli.common import HelpFormatter, config_error, exit_help
from rovd.config import ConfigError, SensorsConfig, load_config
from rovd.config.locate import VEHICLE
from rovd.drivers import SENSORS, Measurement, sensor_driver_class
from rovd.estimation.freshness import FreshnessRule, SensorFreshness

_ANGLES = ("heading", "pitch", "roll", "dtheta_z", "dr_roll", "dr_pitch", "dr_yaw")
_RATES = ("rate", "p", "q")
_UNITS = {
    "pressure": ("Pa", ".1f"),
    "vx": ("m/s", ".4f"),
    "vy": ("m/s", ".4f"),
    "vz": ("m/s", ".4f"),
    "fom": ("m/s", ".4f"),
    "var_vx": ("m2/s2", ".3g"),
    "var_vy": ("m2/s2", ".3g"),
    "var_vz": ("m2/s2", ".3g"),
    "latency": ("s", ".4f"),
    "age": ("s", ".3f"),
    "valid": ("", "g"),
    "status": ("", "g"),
    "quality": ("", "g"),
    "hdop": ("", "g"),
}
"""Display unit and format of the values that are not lengths [m] or angles."""


def add_probe_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``probe`` subcommand (``func=run_probe``)."""
    p = subparsers.add_parser(
        "probe",
        help="read one sensor and report what arrives",
        description="Open one sensor with its configured driver, print readings as they "
        "arrive, then the rate, frames accepted/rejected and the last values.",
        epilog=exit_help(e0="frames accepted", e1="no frame accepted", e2="bad config or option"),
        formatter_class=HelpFormatter,
    )
    p.add_argument("sensor", choices=sorted(SENSORS), help="which sensor driver")
    p.add_argument(
        "--port",
        help="pyserial URL (device, /dev/pts/N, loop://; the DVL also tcp://host:port); "
        "default: config",
    )
    p.add_argument("--baudrate", type=int_range(1), help="line speed [baud]; default: config")
    p.add_argument(
        "--config",
        help=f"config file for the sensor settings ({VEHICLE.help})",
    )
    p.add_argument("--duration", type=positive("seconds"), default=10.0, help="seconds to listen")
    p.add_argument("--json", action="store_true", help="print one JSON summary object")
    p.set_defaults(func=run_probe)
    return p


def _sensors_config(path: str | None) -> SensorsConfig:
    return load_config(path).sensors


def _fmt(values: dict[str, float]) -> str:
    parts = []
    for k, v in values.items():
        if k in _ANGLES or k in _RATES:
            unit = "deg/s" if k in _RATES else "deg"
            parts.append(f"{k}={math.degrees(v):.3f} {unit}")
        else:
            unit, spec = _UNITS.get(k, ("m", ".4f"))
            parts.append(f"{k}={v:{spec}} {unit}".rstrip())
    return "  ".join(parts)


def _json_values(values: dict[str, float]) -> dict[str, float | None]:
    """``values`` with NaN (a DVL without bottom lock, an absent field) as null: JSON has no
    NaN."""
    return {k: (v if math.isfinite(v) else None) for k, v in values.items()}


async def _listen(driver: Any, duration: float, on_measurement: Any) -> None:
    task = asyncio.create_task(driver.run(on_measurement))
    try:
        done, _ = await asyncio.wait({task}, timeout=max(duration, 0.0))
        if task in done:
            task.result()
    finally:
        driver.close()
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


def run_probe(args: argparse.Namespace) -> int:
    """Run ``rovd probe`` with parsed arguments; returns the exit status."""
    try:
        sensors = _sensors_config(args.config)
    except ConfigError as e:
        return config_error("rovd probe", e)
    settings = sensors.get(args.sensor)
    kwargs = settings.driver_kwargs()
    if args.baudrate is not None:
        kwargs["baudrate"] = args.baudrate
    url = args.port or settings.port
    driver = sensor_driver_class(args.sensor)(url, **kwargs)
    arrivals: list[float] = []
    t_start = time.monotonic()

    fresh = SensorFreshness(args.sensor, FreshnessRule(**settings.freshness_rule()))

    def on_measurement(m: Measurement) -> None:
        fresh.observe(m)
        arrivals.append(m.t)
        if not args.json:
            print(f"{m.t - t_start:8.3f} s  {_fmt(m.values)}", flush=True)

    if not args.json:
        print(f"probing {args.sensor} on {url} for {args.duration:g} s", flush=True)
    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(_listen(driver, args.duration, on_measurement))
    h = driver.health
    n = len(arrivals)
    span = arrivals[-1] - arrivals[0] if n >= 2 else 0.0
    rate = (n - 1) / span if span > 0 else 0.0
    last = driver.latest
    summary = {
        "sensor": args.sensor,
        "port": url,
        "duration_s": args.duration,
        "accepted": h.accepted,
        "rejected": dict(sorted(h.rejected.items())),
        "reconnects": h.reconnects,
        "skipped_bytes": driver.skipped_bytes,
        "rate_hz": rate,
        "last": _json_values(last.values) if last is not None else None,
        "stale": fresh.verdict(time.monotonic()).stale,
        "last_error": driver.last_error,
    }
    if args.json:
        print(json.dumps(summary))
    else:
        rejected = ", ".join(f"{k} {v}" for k, v in summary["rejected"].items()) or "none"
        print(f"accepted {h.accepted}, rejected: {rejected}, reconnects {h.reconnects}")
        print(f"rate {rate:.2f} Hz")
        print(f"last: {_fmt(last.values) if last is not None else 'no frame'}")
        if driver.last_error:
            print(f"last error: {driver.last_error}")
    return 0 if h.accepted else 1
