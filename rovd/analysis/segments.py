"""The data of an identification (``rovd identify``): per DOF the stretches of a run log
where it was enabled in active mode, as segments of thrust τ and body velocity v, and the
checks that refuse data that cannot give a model of eq. (3).

The thrust is the logged force, or the thrust the logged currents make through ``k_t`` and the
thruster geometry (what was delivered when the allocation saturated); the velocity the
zero-phase derivative of the logged positions (default) or the daemon's causal estimate.
Bad logs are refused with :class:`IdentifyError` naming the problem: no rows for the DOF, NaN,
too short, a DOF that never moves, thrust that never changes, saturation throughout, data that
cannot separate the four parameters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rovd import DOFS
from rovd.frames import world_to_body

Array = NDArray[np.float64]

MIN_SECONDS = 10.0
"""Shortest usable data per DOF [s]: a few time constants ``m/(d_q |v|)`` of the JHUROV."""
MIN_SAMPLES = 200
MIN_SPEED = 1e-3
"""A DOF whose |v| never exceeds this [m/s | rad/s] did not move (Table V noise is below it
after the velocity filter, so a still vehicle's estimate stays under it)."""
SMOOTH_S = 0.6
"""Window of the zero-phase velocity [s] (``--smooth``): a local cubic over 0.6 s passes the
trials' content (profiles up to 0.5 Hz: derivative gain 0.998; 1 Hz: 0.97) and averages the
10 Hz SHARPS fixes six at a time."""
VELOCITY_SOURCES = ("positions", "estimate")
MAX_CONDITION = 1e3
"""Largest condition number of the column-normalised regressor before the data is called
too poor to separate m, d_q, d_l, b. A trial of the shipped profiles gives 5-7; thrust exactly
proportional to velocity gives ~1e4 through the zero-phase derivative (its ends differ) and
more through an exact one."""


class IdentifyError(ValueError):
    """The logs cannot give a model for a DOF; the message names the DOF and the problem."""


@dataclass(frozen=True)
class Segment:
    """One contiguous stretch of one DOF: ``tau[k]`` is held over ``[t[k], t[k+1])``."""

    t: Array
    v: Array
    tau: Array
    source: str = ""

    @property
    def seconds(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    def split(self, holdout: float) -> tuple[Segment, Segment | None]:
        """The fitting part and the last ``holdout`` fraction (None if too short to use)."""
        n = self.t.size
        k = round(n * (1.0 - holdout))
        if holdout <= 0 or n - k < 20 or k < 20:
            return self, None
        fit = Segment(self.t[: k + 1], self.v[: k + 1], self.tau[: k + 1], self.source)
        held = Segment(self.t[k:], self.v[k:], self.tau[k:], self.source + " (held out)")
        return fit, held


def thrust_from_currents(log: dict[str, np.ndarray], allocator: Any) -> Array | None:
    """The body wrench (N, 4) the logged currents make: ``B · f(i)`` with ``f = k_t i`` (§IV,
    forward or reverse k_t), or None when the log has no current columns for every thruster.
    This is what the thrusters delivered when the allocation saturated, where the logged τ is
    what the controller asked for."""
    cols = [f"i{j}" for j in range(allocator.n)]
    if not all(c in log for c in cols) or f"i{allocator.n}" in log:
        return None
    currents = np.column_stack([log[c] for c in cols])
    return (allocator.b @ allocator.forces_for(currents).T).T


def smooth_derivative(t: Array, x: Array, window_s: float = SMOOTH_S, order: int = 3) -> Array:
    """dx/dt by a zero-phase local polynomial (Savitzky-Golay) fit: at each sample a
    polynomial of ``order`` is fitted by least squares to the samples within ``window_s``
    around it (at the ends, the first or last whole window) and differentiated there.

    Zero-phase because the window is symmetric: unlike the daemon's causal estimate it neither
    lags nor flattens the velocity's peaks, which is where eq. (3)'s quadratic drag shows; it
    needs the future, which offline is there. Fitted in the samples' own times, so a tick's
    jitter does not bias it. numpy only, in blocks of rows to bound memory."""
    n = t.size
    if n < 2:
        return np.zeros(n)
    h = float(np.median(np.diff(t)))
    half = round(0.5 * window_s / h) if h > 0 else 0
    half = min(max(half, order), (n - 1) // 2)
    if half < 1:
        return np.gradient(x, t)
    p = min(order, 2 * half)
    offsets = np.arange(-half, half + 1)
    centres = np.clip(np.arange(n), half, n - 1 - half)
    scale = half * h
    out = np.empty(n)
    powers = np.arange(p + 1)
    for a in range(0, n, 4096):
        b = min(n, a + 4096)
        idx = centres[a:b, None] + offsets[None, :]
        u = (t[idx] - t[a:b, None]) / scale  # local time about the sample, O(1)
        vand = u[..., None] ** powers  # (rows, window, p + 1)
        vt = np.swapaxes(vand, 1, 2)
        coef = np.linalg.solve(vt @ vand, vt @ x[idx][..., None])[..., 0]
        out[a:b] = coef[:, 1] / scale
    return out


def _position_columns(dof: str) -> list[str]:
    """The logged world positions a DOF's body velocity comes from: x1 and x2 need both
    horizontal positions and the heading (they rotate with it, Table I)."""
    return ["x1_x", "x2_x", "x4_x"] if dof in ("x1", "x2") else [f"{dof}_x"]


def velocity_from_positions(
    t: Array, cols: dict[str, Array], dof: str, window_s: float = SMOOTH_S
) -> Array:
    """The body velocity of ``dof`` from the logged world positions ``cols`` (the columns of
    :func:`_position_columns`) by :func:`smooth_derivative`: x1, x2 differentiated in the world
    frame and turned into the body frame at the logged heading (``rovd.frames``); headings
    unwrapped first."""
    d = {
        k: smooth_derivative(t, np.unwrap(x) if k == "x4_x" else x, window_s)
        for k, x in cols.items()
    }
    if dof in ("x1", "x2"):
        u, w = world_to_body(d["x1_x"], d["x2_x"], cols["x4_x"])
        return u if dof == "x1" else w
    return d[f"{dof}_x"]


def segments_from_log(
    log: dict[str, np.ndarray],
    dof: str,
    source: str = "",
    thrust: Array | None = None,
    velocity: str = "positions",
    window_s: float = SMOOTH_S,
) -> list[Segment]:
    """The stretches of ``log`` where ``dof`` was enabled in active mode, cut at time gaps.

    ``thrust`` (N, 4): the delivered wrench (:func:`thrust_from_currents`); without it the
    logged τ is used and ticks where the DOF saturated are left out (τ there is what was asked,
    not what was delivered). ``velocity``: ``"positions"`` (default), the zero-phase derivative
    of the logged positions over each segment (:func:`velocity_from_positions`, window
    ``window_s``); ``"estimate"``, the daemon's logged estimate ``xN_v`` (causal: it lags).

    Raises:
        IdentifyError: the log lacks the DOF's columns, or NaN/inf in the used rows.
    """
    i = DOFS.index(dof)
    if velocity not in VELOCITY_SOURCES:
        raise IdentifyError(f"unknown velocity source {velocity!r} (positions or estimate)")
    pos_cols = _position_columns(dof) if velocity == "positions" else []
    need = ["t", f"{dof}_en", f"{dof}_v", f"{dof}_tau", *pos_cols]
    missing = [c for c in need if c not in log]
    if missing:
        raise IdentifyError(f"{source}: not a run log with {dof} (no {', '.join(missing)})")
    t = np.asarray(log["t"], dtype=float)
    on = np.asarray(log[f"{dof}_en"], dtype=float) > 0
    if "mode" in log:
        on &= np.asarray(log["mode"]) == "active"
    tau = thrust[:, i] if thrust is not None else np.asarray(log[f"{dof}_tau"], dtype=float)
    v = np.asarray(log[f"{dof}_v"], dtype=float)
    pos = {c: np.asarray(log[c], dtype=float) for c in pos_cols}
    sat = np.asarray(log.get(f"{dof}_sat", np.zeros(t.size)), dtype=float) > 0
    finite = np.isfinite(t) & np.isfinite(tau)
    finite &= (
        np.isfinite(v) if not pos else np.logical_and.reduce([np.isfinite(x) for x in pos.values()])
    )
    bad = on & ~finite
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        what = f"{dof}_v" if not pos else ", ".join(pos_cols)
        raise IdentifyError(
            f"{dof}: {int(bad.sum())} row(s) with NaN or inf in t, {what} or thrust while "
            f"enabled ({source}, first at t = {t[k]:.3f} s)"
        )
    if thrust is None:
        on &= ~sat
    # A tick's τ is held until the next tick, so a row is usable only if the next one is too,
    # and a gap (missed ticks, dropped rows) ends a segment.
    segs: list[Segment] = []
    if t.size < 2:
        return segs
    dt = np.diff(t)
    h = float(np.median(dt[dt > 0])) if np.any(dt > 0) else 0.0
    joined = (dt > 0) & (dt < 3.0 * h) & on[:-1] & on[1:]
    k = 0
    n = t.size
    while k < n - 1:
        if not joined[k]:
            k += 1
            continue
        j = k
        while j < n - 1 and joined[j]:
            j += 1
        # rows k..j, τ of rows k..j-1 used
        tk = t[k : j + 1].copy()
        if pos:
            vk = velocity_from_positions(
                tk, {c: x[k : j + 1] for c, x in pos.items()}, dof, window_s
            )
        else:
            vk = v[k : j + 1].copy()
        segs.append(Segment(tk, vk, tau[k : j + 1].copy(), source))
        k = j + 1
    return segs


def check_data(segs: Sequence[Segment], dof: str, sat_fraction: float | None = None) -> None:
    """Refuse data that cannot give a model, naming the problem.

    Raises:
        IdentifyError: no data, too short, never moving, no thrust excitation, saturated
            throughout, or a regressor too poorly conditioned to separate the parameters.
    """
    if not segs:
        if sat_fraction is not None and sat_fraction >= 0.999:
            raise IdentifyError(f"{dof}: saturated throughout: no tick with the thrust asked for")
        raise IdentifyError(f"{dof}: never enabled in active mode in these logs")
    seconds = sum(s.seconds for s in segs)
    samples = sum(s.t.size for s in segs)
    if seconds < MIN_SECONDS or samples < MIN_SAMPLES:
        raise IdentifyError(
            f"{dof}: too short: {seconds:.1f} s, {samples} samples "
            f"(need {MIN_SECONDS:.0f} s and {MIN_SAMPLES})"
        )
    v = np.concatenate([s.v for s in segs])
    tau = np.concatenate([s.tau for s in segs])
    if np.max(np.abs(v)) < MIN_SPEED:
        raise IdentifyError(
            f"{dof}: never moves: max |v| = {np.max(np.abs(v)):.2g} (need {MIN_SPEED:g})"
        )
    if np.std(tau) <= 1e-9 * max(1.0, float(np.max(np.abs(tau)))):
        raise IdentifyError(
            f"{dof}: no excitation: thrust constant at {float(np.mean(tau)):.4g} throughout"
        )
    if sat_fraction is not None and sat_fraction >= 0.999:
        raise IdentifyError(f"{dof}: saturated throughout: the thrust delivered was capped")
    reg = np.column_stack([tau, v * np.abs(v), v, np.ones_like(v)])
    cond = _condition(reg)
    if cond > MAX_CONDITION:
        raise IdentifyError(
            f"{dof}: no excitation that separates m, d_q, d_l, b: thrust and velocity are "
            f"(nearly) proportional (condition number {cond:.2g}); vary the amplitude and "
            f"frequency of the excitation"
        )


def _condition(a: Array) -> float:
    norms = np.linalg.norm(a, axis=0)
    if np.any(norms == 0):
        return math.inf
    s = np.linalg.svd(a / norms, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else math.inf
