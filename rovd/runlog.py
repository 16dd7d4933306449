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


class RunLog:
    """Append rows to ``path``; ``write`` is cheap, ``flush`` runs at most every interval."""

    def __init__(self, path: str | Path, n_thrusters: int, flush_interval_s: float = 0.5):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: io.TextIOWrapper = open(self.path, "w", buffering=1 << 16)  # noqa: SIM115
        self._f.write(",".join(columns(n_thrusters)) + "\n")
        self.flush_interval_s = flush_interval_s
        self._last_flush = -math.inf
        self.rows = 0

    def write(self, now: float, values: Sequence[object]) -> None:
        self._f.write(",".join(map(str, values)) + "\n")
        self.rows += 1
        if now - self._last_flush >= self.flush_interval_s:
            self._f.flush()
            self._last_flush = now

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()
