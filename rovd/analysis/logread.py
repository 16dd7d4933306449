"""Reading the daemon's run logs: CSV, MCAP and Parquet alike, as columns named as the CSV's
(``rovd.records.csvrow.columns``), plus what a file says of its run besides the ticks (thruster
names, metadata, events). By content, not by name: the MCAP and Parquet magics. Several files
(rotated parts of one run) are read in order as one; a last line cut short by a crash is left
out. ``rovd report``, ``rovd identify`` and ``rovd log convert`` read through here.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rovd import DOFS, SENSORS

MCAP_MAGIC = b"\x89MCAP0\r\n"
PARQUET_MAGIC = b"PAR1"
PARQUET_HINT = "Parquet needs pyarrow: pip install 'rovd[parquet]'"


def is_mcap(path: str | Path) -> bool:
    """By content, not name: the MCAP magic."""
    with open(path, "rb") as f:
        return f.read(8) == MCAP_MAGIC


def read_log(paths: Sequence[str | Path]) -> dict[str, np.ndarray]:
    """Columns of one or more run logs (CSV with the same header, or MCAP) as arrays, named as
    the CSV's (``rovd.records.csvrow.columns``); ``mode`` as strings.

    Raises:
        ValueError: a file is empty, not a run log, or its columns differ from the first's.
    """
    return read_run(paths)[0]


def is_parquet(path: str | Path) -> bool:
    """By content, not name: Parquet's magic."""
    with open(path, "rb") as f:
        return f.read(4) == PARQUET_MAGIC


def read_run(paths: Sequence[str | Path]) -> tuple[dict[str, np.ndarray], RunInfo]:
    """:func:`read_log` and what the files say of the run (thruster names, MCAP metadata)."""
    kinds = {("mcap" if is_mcap(p) else "parquet" if is_parquet(p) else "csv") for p in paths}
    if len(kinds) > 1:
        raise ValueError("give run logs of one format (CSV, MCAP or Parquet), not a mix")
    if kinds == {"mcap"}:
        return _read_mcap(paths)
    if kinds == {"parquet"}:
        return _read_parquet(paths)
    return _read_csv(paths), RunInfo()


def _read_parquet(paths: Sequence[str | Path]) -> tuple[dict[str, np.ndarray], RunInfo]:
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise ValueError(PARQUET_HINT) from None
    parts: list[dict[str, np.ndarray]] = []
    info = RunInfo()
    for p in paths:
        table = pq.read_table(p)
        meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
        if not info.metadata:
            info.metadata = meta
        if info.thrusters is None and "thrusters" in meta:
            info.thrusters = list(json.loads(meta["thrusters"]))
        cols = {name: table.column(name).to_numpy() for name in table.column_names}
        if parts and list(cols) != list(parts[0]):
            raise ValueError(f"{p}: columns differ from {paths[0]}")
        parts.append(cols)
    out = {k: np.concatenate([c[k] for c in parts]) for k in parts[0]}
    if "mode" in out:
        out["mode"] = out["mode"].astype(str)
    return out, info


def _read_csv(paths: Sequence[str | Path]) -> dict[str, np.ndarray]:
    head: list[str] | None = None
    rows: list[list[str]] = []
    for p in paths:
        with open(p, newline="") as f:
            reader = csv.reader(f)
            h = next(reader, None)
            if h is None:
                raise ValueError(f"{p}: empty file")
            if head is None:
                head = h
            elif h != head:
                raise ValueError(f"{p}: header differs from {paths[0]}")
            # A crash can leave a last line cut short: keep only complete rows.
            rows += [r for r in reader if len(r) == len(h)]
    assert head is not None
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(head):
        col = [r[j] for r in rows]
        try:
            out[name] = np.array(col, dtype=float)
        except ValueError:
            out[name] = np.array(col)
    return out


class RunInfo:
    """What a log says of its run besides the ticks: thruster names and metadata, events."""

    def __init__(
        self,
        thrusters: list[str] | None = None,
        metadata: dict[str, str] | None = None,
        events: list[dict[str, Any]] | None = None,
    ):
        self.thrusters = thrusters
        self.metadata = metadata or {}
        self.events = events or []


_TICK_TOPICS = (
    "/rovd/health",
    "/rovd/state",
    "/rovd/reference",
    "/rovd/error",
    "/rovd/tau",
    "/rovd/estimates",
    "/rovd/currents",
)


_BELIEFS = "/rovd/beliefs"  # the estimator's beliefs, absent from older logs


def _float_or_nan(v: Any) -> float:
    """A logged number; NaN where the log has none (JSON null)."""
    return math.nan if v is None else float(v)


def _read_mcap(paths: Sequence[str | Path]) -> tuple[dict[str, np.ndarray], RunInfo]:
    from rovd.records.topics import PSI_KEYS
    from rovd.runtime.mcaplog import read_mcap  # mcap only when one is read

    rows: list[dict[str, Any]] = []
    info = RunInfo()
    for p in paths:
        meta, messages = read_mcap(p)
        rovd_meta = meta.get("rovd", {})
        if not info.metadata:
            info.metadata = rovd_meta
        if info.thrusters is None and "thrusters" in rovd_meta:
            info.thrusters = list(json.loads(rovd_meta["thrusters"]))
        # A tick's messages go into one chunk, so a whole chunk holds whole ticks; a tick is
        # kept when every topic has it (a file cut short drops its last, incomplete chunk).
        pending: dict[float, dict[str, Any]] = {}
        order: list[float] = []
        for topic, _, body in messages:
            if topic == "/rovd/events":
                info.events.append(body)
                continue
            if topic not in _TICK_TOPICS and topic != _BELIEFS:
                continue
            t = body["t"]
            if t not in pending:
                pending[t] = {}
                order.append(t)
            pending[t][topic] = body
        rows += [pending[t] for t in order if all(k in pending[t] for k in _TICK_TOPICS)]
    if info.thrusters is None and rows:
        info.thrusters = list(rows[0]["/rovd/currents"]["current_A"])
    names = info.thrusters or []
    out: dict[str, list[Any]] = {}

    def put(name: str, value: Any) -> None:
        out.setdefault(name, []).append(value)

    for r in rows:
        h = r["/rovd/health"]
        put("t", h["t"])
        put("t_utc", h["t_utc"])
        put("mode", h["mode"])
        for k in ("lateness_us", "compute_us", "send_us", "sample_age_ms"):
            put(k, _float_or_nan(h[k]))
        put("missed", float(h["missed"]))
        for d in DOFS:
            st, ref, err = r["/rovd/state"][d], r["/rovd/reference"][d], r["/rovd/error"][d]
            tau, est = r["/rovd/tau"][d], r["/rovd/estimates"][d]
            put(f"{d}_en", float(st["enabled"]))
            put(f"{d}_trk", float(st["tracking"]))
            put(f"{d}_x_d", _float_or_nan(ref["x_d"]))
            put(f"{d}_v_d", _float_or_nan(ref["v_d"]))
            put(f"{d}_x", _float_or_nan(st["x"]))
            put(f"{d}_v", _float_or_nan(st["v"]))
            put(f"{d}_dx", _float_or_nan(err["dx"]))
            put(f"{d}_dv", _float_or_nan(err["dv"]))
            for k in ("tau", "tau_ff", "tau_p", "tau_d"):
                put(f"{d}_{k}", _float_or_nan(tau[k]))
            put(f"{d}_sat", float(tau["saturated"]))
            for k in PSI_KEYS:
                put(f"{d}_{k}", _float_or_nan(est[k]))
        cur = r["/rovd/currents"]["current_A"]
        for j, n in enumerate(names):
            put(f"i{j}", _float_or_nan(cur.get(n)))
        b = r.get(_BELIEFS)
        if b is not None:  # logs written before the topic existed have none
            put("heading_offset", _float_or_nan(b["heading_offset"]))
            put("heading_correction", _float_or_nan(b["heading_correction"]))
            for d in DOFS:
                put(f"{d}_refused", float(b[d]["refused"]))
            for d in DOFS:
                put(f"{d}_restarts", float(b[d]["restarts"]))
            for n in SENSORS:
                put(f"suspect_{n}", float(b["suspect"][n]))
    if not rows:
        raise ValueError(f"{paths[0]}: no whole tick in this MCAP file")
    cols = {k: (np.array(v) if k == "mode" else np.array(v, dtype=float)) for k, v in out.items()}
    return cols, info


def thruster_names(config: str | None, n: int) -> list[str] | None:
    """Thruster names of ``config`` (else the config ``rovd run`` would find), when it has ``n``
    thrusters; none otherwise (a CSV names currents only i0, i1, ...).

    Raises:
        ConfigError: ``config`` was given and cannot be read or is not valid (one found by
            the lookup that cannot be read only means no names).
    """
    from rovd.config import ConfigError, load_config
    from rovd.config.locate import find_config

    try:
        cfg = load_config(str(find_config(config)))
    except (ConfigError, OSError, ValueError):
        if config is not None:
            raise
        return None
    names = [u.name for u in cfg.thrusters.unit]
    return names if len(names) == n else None
