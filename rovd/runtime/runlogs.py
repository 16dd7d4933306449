"""The daemon's run logs as ``[daemon.log]`` asks: which formats, where, fed one record each tick.

:func:`open_run_logs` opens the CSV (:mod:`rovd.runtime.runlog`), the MCAP
(:mod:`rovd.runtime.mcaplog`) or both, sharing one UTC clock and one run number;
:class:`RunLogs` hands each of them the same tick record.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rovd.records.tick import TickRecord
from rovd.runtime.logfiles import set_aside
from rovd.runtime.runlog import RunLog
from rovd.runtime.wallclock import WallClock

log = logging.getLogger("rovd.runlog")


class RunLogs:
    """The daemon's run logs (CSV, MCAP or both) fed the same records, with one UTC clock."""

    def __init__(self, logs: Sequence[RunLog], wall: WallClock):
        self.logs = list(logs)
        self.wall = wall

    def write(self, now: float, rec: TickRecord) -> None:
        rec.t_utc = self.wall.utc(now)  # once, so every format carries the same instant
        for run_log in self.logs:
            run_log.write(now, rec)

    def stats(self) -> dict[str, Any]:
        """The first log's counters; with both formats, the MCAP's under ``mcap``."""
        st = self.logs[0].stats()
        if len(self.logs) > 1:
            st["mcap"] = self.logs[1].stats()
        return st

    def write_summary(self, name: str, data: dict[str, Any]) -> Path | None:
        """``data`` as JSON beside the first log (``run.csv`` -> ``run.<name>.json``), once at
        the end of a run; best-effort (None when it could not be written)."""
        import json

        path = self.logs[0].path
        out = path.with_name(f"{path.stem}.{name}.json")
        try:
            out.write_text(json.dumps(data, indent=1) + "\n")
        except OSError as e:
            log.warning("run log: %s not written: %s", out, e)
            return None
        return out

    def close(self, timeout_s: float = 2.0) -> None:
        for run_log in self.logs:
            run_log.close(timeout_s)


def log_paths(path: str | Path, fmt: str | None) -> tuple[Path | None, Path | None]:
    """``(csv, mcap)`` paths of ``daemon.log``: ``fmt`` none follows the suffix (``.mcap``:
    MCAP, else CSV); with both, the CSV is ``path`` (``.csv`` for a ``.mcap`` path) and the
    MCAP is ``path`` with the suffix ``.mcap``."""
    p = Path(path)
    fmt = fmt or ("mcap" if p.suffix == ".mcap" else "csv")
    csv_p = p if p.suffix != ".mcap" else p.with_suffix(".csv")
    mcap_p = p.with_suffix(".mcap")
    return (csv_p if fmt in ("csv", "both") else None, mcap_p if fmt in ("mcap", "both") else None)


def run_metadata(cfg: Any) -> dict[str, str]:
    """What a run log records once per part: version, config, thruster names, start time."""
    import json
    import socket
    from datetime import UTC, datetime
    from importlib.metadata import PackageNotFoundError, version

    try:
        ver = version("rovd")
    except PackageNotFoundError:
        ver = "unknown"
    return {
        "version": ver,
        "started_utc": datetime.now(UTC).isoformat(timespec="microseconds"),
        "host": socket.gethostname(),
        "thrusters": json.dumps([u.name for u in cfg.thrusters.unit]),
        "controllers": json.dumps({d: c.controller for d, c in cfg.control.dof.items()}),
        "config": cfg.model_dump_json(),
    }


def open_run_logs(cfg: Any, simulated: bool = False) -> RunLogs | None:
    """The run logs ``cfg.daemon.log`` asks for (none without a path); ``simulated``: the loop
    runs on a lock-step clock."""
    log_cfg = cfg.daemon.log
    if not log_cfg.path:
        return None
    csv_p, mcap_p = log_paths(log_cfg.path, log_cfg.format)
    try:  # both formats of the previous run under one run number
        set_aside([p for p in (csv_p, mcap_p) if p is not None], log_cfg.keep_parts)
    except OSError as e:  # each log tries again on its own and reports what it cannot do
        log.warning("run log: the previous run could not be set aside: %s", e)
    rotate = None if log_cfg.rotate_mb is None else int(log_cfg.rotate_mb * 1e6)
    wall = WallClock(simulated=simulated)
    names = [u.name for u in cfg.thrusters.unit]
    logs: list[RunLog] = []
    if csv_p is not None:
        logs.append(
            RunLog(
                csv_p, len(names), log_cfg.flush_interval_s, rotate, log_cfg.keep_parts, wall=wall
            )
        )
    if mcap_p is not None:
        from rovd.runtime.mcaplog import McapLog  # mcap and zstd load only when asked for

        logs.append(
            McapLog(
                mcap_p,
                names,
                run_metadata(cfg),
                log_cfg.flush_interval_s,
                rotate,
                log_cfg.keep_parts,
                wall=wall,
                events_from=logging.getLogger("rovd"),
            )
        )
    return RunLogs(logs, wall)
