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


def paper_norms(
    x_d: np.ndarray,
    x_p: np.ndarray,
    v_d: np.ndarray,
    v_p: np.ndarray,
    angular: bool = False,
) -> tuple[float, float]:
    """The §V-A norms of one DOF over the samples given: ``X_err = mean|x_d - x_p|``,
    ``V_err = mean|v_d - v_p|`` (positions world, velocities body, Table I; an angle's error is
    wrapped into [-pi, pi) so a heading that wound once more is not a 2 pi error).

    Raises:
        ValueError: no samples, or arrays of different lengths.
    """
    x_d, x_p, v_d, v_p = (np.asarray(a, dtype=float) for a in (x_d, x_p, v_d, v_p))
    n = x_d.shape[0]
    if n == 0 or any(a.shape != (n,) for a in (x_p, v_d, v_p)):
        raise ValueError("paper_norms needs four 1-D arrays of one non-zero length")
    dx = x_d - x_p
    if angular:
        dx = wrap_angle(dx)
    return float(np.mean(np.abs(dx))), float(np.mean(np.abs(v_d - v_p)))


UNITS: dict[str, tuple[str, str]] = {
    "x1": ("m", "m/s"),
    "x2": ("m", "m/s"),
    "x3": ("m", "m/s"),
    "x4": ("rad", "rad/s"),
}
"""The units of X_err and V_err per DOF (Table I: positions in m, the heading in rad)."""


def norms_table(norms: dict[str, dict], label: str = "") -> list[str]:
    """The lines of a table for people: per tracked DOF X_err and V_err with their units and
    the seconds tracked (``norms`` as :func:`tracking_norms` or the lock-step runner give
    them; a DOF that never tracked has no line); ``label`` (a controller) heads a column of
    its own when given."""
    first = f"{'controller':<10} " if label else ""
    lead = f"{label:<10} " if label else ""
    lines = [f"{first}{'DOF':<4} {'X_err':>16} {'V_err':>18} {'tracked':>10}"]
    for d in (d for d in DOFS if d in norms):
        n = norms[d]
        ux, uv = UNITS[d]
        lines.append(
            f"{lead}{d:<4} {n['x_err']:>12.5f} {ux:<3} {n['v_err']:>12.5f} {uv:<5} "
            f"{n['seconds']:>8.1f} s"
        )
    return lines


def station_rms(
    run: dict[str, np.ndarray], truth: dict[str, np.ndarray], after_s: float = 0.0
) -> dict[str, float]:
    """Station keeping against the truth: RMS of the horizontal distance (x1, x2), the depth
    (x3) and the heading (x4, wrapped) between the hold point of the run log and the bench's
    truth at the same instants, over the ticks where every DOF is active and tracking, from
    ``after_s`` [s] after the first such tick (the approach and the filters' settling left
    out); ``seconds`` counted. Empty if no tick qualifies."""
    eta, _ = truth_at(truth, run["t"])
    on = (run["mode"] == "active") & np.all([run[f"{d}_trk"] > 0 for d in DOFS], axis=0)
    if not on.any():
        return {}
    on &= run["t"] >= run["t"][on][0] + after_s
    if not on.any():
        return {}
    dx = [run[f"{d}_x_d"][on] - eta[i][on] for i, d in enumerate(DOFS)]
    dx[3] = wrap_angle(dx[3])
    return {
        "horizontal": float(np.sqrt(np.mean(dx[0] ** 2 + dx[1] ** 2))),
        "depth": float(np.sqrt(np.mean(dx[2] ** 2))),
        "heading": float(np.sqrt(np.mean(dx[3] ** 2))),
        "seconds": float(run["t"][on][-1] - run["t"][on][0]),
    }


def horizontal_move(truth: dict[str, np.ndarray], t0: float, span: float) -> float:
    """The farthest the true vehicle gets, horizontally [m], from where it was at bench time
    ``t0`` [s] over the ``span`` [s] after it (NaN if the truth log does not cover it)."""
    t = truth["t"]
    on = (t >= t0) & (t <= t0 + span)
    if not on.any():
        return float("nan")
    x0, y0 = np.interp(t0, t, truth["eta0"]), np.interp(t0, t, truth["eta1"])
    return float(np.max(np.hypot(truth["eta0"][on] - x0, truth["eta1"][on] - y0)))
