"""Tracking norms of a bench run: the paper's ``X_err = mean|x_d - x_p|``, ``V_err``.

``x_d, v_d`` come from the daemon's run log; ``x_p, v_p`` are the bench's truth at the same
CLOCK_MONOTONIC instants (linear interpolation of the truth log), so the norms measure the
vehicle, not the estimator. Only ticks where the DOF tracks its trajectory proper count (after
the bumpless approach).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from rovd import DOFS
from rovd.frames import body_to_world_rates, wrap_angle


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    head, body = rows[0], rows[1:]
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(head):
        col = [r[j] for r in body if len(r) == len(head)]
        try:
            out[name] = np.array(col, dtype=float)
        except ValueError:
            out[name] = np.array(col)
    return out


def truth_at(truth: dict[str, np.ndarray], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World position and world velocity (4, n) of the truth at monotonic times ``t``."""
    tt = truth["t_mono"]
    eta = np.array([np.interp(t, tt, truth[f"eta{i}"]) for i in range(4)])
    nu = np.array([np.interp(t, tt, truth[f"nu{i}"]) for i in range(4)])
    return eta, body_to_world_rates(nu, eta[3])


def tracking_norms(run: dict[str, np.ndarray], truth: dict[str, np.ndarray]) -> dict[str, dict]:
    """Per tracked DOF: X_err, V_err (vs truth), the same vs the daemon's estimate, samples."""
    eta, vel = truth_at(truth, run["t"])
    out: dict[str, dict] = {}
    for i, d in enumerate(DOFS):
        on = (run[f"{d}_trk"] > 0) & (run["mode"] == "active")
        if not on.any():
            continue
        dx = run[f"{d}_x_d"][on] - eta[i][on]
        if d == "x4":
            dx = wrap_angle(dx)
        out[d] = {
            "x_err": float(np.mean(np.abs(dx))),
            "v_err": float(np.mean(np.abs(run[f"{d}_v_d"][on] - vel[i][on]))),
            "x_err_estimate": float(np.mean(np.abs(run[f"{d}_dx"][on]))),
            "samples": int(on.sum()),
            "seconds": float(run["t"][on][-1] - run["t"][on][0]),
        }
    return out
