"""The per-tick run log: CSV that any tool opens, flushed at a bounded interval.

One header line, then one row per logged tick. A crash loses at most ``flush_interval_s`` of
rows (plus the OS's own buffering, which a power cut can also take).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from pathlib import Path

from . import DOFS

PER_DOF = (
    "en",
    "trk",
    "x_d",
    "v_d",
    "x",
    "v",
    "dx",
    "dv",
    "tau",
    "tau_ff",
    "tau_p",
    "tau_d",
    "sat",
    "m_hat",
    "d_q_hat",
    "d_l_hat",
    "b_hat",
)


def columns(n_thrusters: int) -> list[str]:
    """Header of the run log. lateness_us: wake-up minus the first grid point not yet served
    (missed ticks included); compute_us: wake-up to the last setpoint sent; send_us: the CAN
    send alone; sample_age_ms: age, when the setpoints leave, of the oldest sample that arrived
    since the previous tick (NaN when none did)."""
    cols = ["t", "mode", "lateness_us", "compute_us", "send_us", "sample_age_ms", "missed"]
    cols += [f"{d}_{c}" for d in DOFS for c in PER_DOF]
    cols += [f"i{j}" for j in range(n_thrusters)]
    return cols


def part_path(path: Path, index: int) -> Path:
    """Part ``index`` of a rotated log: ``run.csv``, ``run.001.csv``, ``run.002.csv``, ..."""
    return path if index == 0 else path.with_name(f"{path.stem}.{index:03d}{path.suffix}")


class RunLog:
    """Append rows to ``path``; ``write`` is cheap, ``flush`` runs at most every interval.

    Rotation: once a part reaches ``rotate_bytes`` the next row starts a new part
    (:func:`part_path`), each with its own header, so every part opens on its own and
    ``rovd report run.csv run.*.csv`` reads the whole run; at most ``keep_parts`` are kept (the
    oldest after the first is deleted), bounding the disk a long mission can use.
    """

    def __init__(
        self,
        path: str | Path,
        n_thrusters: int,
        flush_interval_s: float = 0.5,
        rotate_bytes: int | None = None,
        keep_parts: int = 100,
    ):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.header = ",".join(columns(n_thrusters)) + "\n"
        self.flush_interval_s = flush_interval_s
        self.rotate_bytes = rotate_bytes
        self.keep_parts = max(2, keep_parts)
        self.part = 0
        self._bytes = 0
        self._f = self._open(self.path)
        self._last_flush = -math.inf
        self.rows = 0

    def _open(self, path: Path) -> io.TextIOWrapper:
        f = open(path, "w", buffering=1 << 16)  # noqa: SIM115 - closed in close()/rotation
        f.write(self.header)
        self._bytes = len(self.header)
        return f

    def _rotate(self) -> None:
        self._f.close()
        self.part += 1
        old = self.part - (self.keep_parts - 1)
        if old >= 1:
            part_path(self.path, old).unlink(missing_ok=True)
        self._f = self._open(part_path(self.path, self.part))
        self._last_flush = -math.inf

    def write(self, now: float, values: Sequence[object]) -> None:
        line = ",".join(map(str, values)) + "\n"
        if self.rotate_bytes is not None and self._bytes + len(line) > self.rotate_bytes:
            self._rotate()
        self._f.write(line)
        self._bytes += len(line)
        self.rows += 1
        if now - self._last_flush >= self.flush_interval_s:
            self._f.flush()
            self._last_flush = now

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()
