"""``rovd identify LOG...``: the plant model of eq. (3) per DOF from a vehicle's own trials (§II).

For each DOF the logs give the thrust τ (logged force, or the thrust the logged currents make
through ``k_t`` and the thruster geometry) and the estimated body velocity v. The model is

    τ = m v̇ + d_q v|v| + d_l v + b                      (eq. 3)
    v̇ = α τ + β v|v| + μ v + ν                          (eq. 5, Table II)

Two identifiers:

``lsq`` (default): least squares in two stages.

1. Equation error through a state-variable filter (SVF). Rather than differentiate a noisy v,
   both sides of eq. (3) go through the same stable filter ``F(s) = λ²/(s+λ)²``; ``s F`` is
   proper, so ``m (sF)[v] + d_q F[v|v|] + d_l F[v] + b F[1] = F[τ]`` is linear in the parameters
   and uses only filtered signals. The same filter on both sides means its lag cancels (unlike
   a Savitzky-Golay or zero-phase derivative fed into an unfiltered τ), and a causal filter has
   no end effects to trim. This stage is only the starting point: the filter's discretisation
   and the noise in the regressors bias it slightly.
2. Output error (simulation error): Levenberg-Marquardt on ``Σ (v_model − v_p)²`` where
   ``v_model`` is eq. (5) integrated with RK4 (``rovd.control.model.rk4_step``) on the log's
   own time grid with τ held over each tick, as the daemon applies it; each segment's initial
   velocity is a nuisance parameter. This is the paper's own criterion (``e`` of §II, in the
   2-norm), it is unbiased under white or coloured noise on v that is independent of τ, and on
   noiseless data it recovers the parameters to the integrator's precision. ``d_q, d_l ≥ 0``
   (eq. 3) are kept by an active set: a drag that comes out negative is fixed at 0 and the rest
   refitted (stated in the notes).

   Confidence intervals: the residuals of a Kalman-filtered velocity are strongly correlated in
   time, so ``σ²(JᵀJ)⁻¹`` would be far too narrow; the covariance is the Newey-West sandwich
   ``(JᵀJ)⁻¹ S (JᵀJ)⁻¹`` with ``S`` the Bartlett-weighted autocovariance of ``J_k r_k`` up to
   a lag set from the residuals' correlation time. Physical intervals follow by the delta
   method from the lumped ones.

``adaptive``: the stable adaptive identifier of §II (an observer with a Lyapunov-stable
gradient law), run over the data in several passes,

    v̂̇ = Φ̂ᵀ f − a (v̂ − v),   Φ̂̇ = −Γ f (v̂ − v),   f = [τ, v|v|, v, 1],

for which ``V = ½(v̂ − v)² + ½ Φ̃ᵀΓ⁻¹Φ̃`` has ``V̇ = −a (v̂ − v)² ≤ 0``; with persistent
excitation Φ̂ → Φ. The law is projected onto eq. (3)'s set (α > 0, β ≤ 0, μ ≤ 0), which keeps
``V̇ ≤ 0`` (the set is convex). Γ is normalised by each regressor's RMS so one gain fits every
DOF. The estimate is the mean of Φ̂ over the last pass; its spread over that pass is reported, not a
statistical interval.

Validation: the last ``holdout`` fraction of every segment is not used for fitting; the fitted
model is simulated on its logged thrust from its first logged velocity and ``e = mean|v_model −
v_p|`` is reported (Table III's error), alongside the same on the fitting part.

Bad logs are refused with :class:`IdentifyError` naming the problem: no rows for the DOF, NaN,
too short, a DOF that never moves, thrust that never changes, saturation throughout, data that
cannot separate the four parameters.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rovd import DOFS
from rovd.control.model import Lumped, lumped_to_physical, rk4_step
from rovd.frames import world_to_body

Array = NDArray[np.float64]

UNITS = {
    "x1": {"m": "kg", "d_q": "kg/m", "d_l": "kg/s", "b": "N"},
    "x4": {"m": "kg m^2/rad", "d_q": "kg m^2", "d_l": "kg m^2/(rad s)", "b": "N m"},
}
UNITS["x2"] = UNITS["x3"] = UNITS["x1"]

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


# ---- reading logs ---------------------------------------------------------------------------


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


# ---- the model on the log's grid ------------------------------------------------------------


def simulate(lp: Lumped, seg: Segment, v0: Array | float) -> Array:
    """Eq. (5) by RK4 on ``seg``'s time grid, τ held over each tick; broadcasts over the
    parameters' shape (one column per parameter set). Returns v (len(t), *shape)."""
    shape = np.broadcast(lp.alpha, lp.beta, lp.mu, lp.nu, np.asarray(v0)).shape
    v = np.broadcast_to(np.asarray(v0, dtype=float), shape).copy()
    x = np.zeros(shape)
    out = np.empty((seg.t.size, *shape))
    out[0] = v
    h = np.diff(seg.t)
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(seg.t.size - 1):
            x, v = rk4_step(lp, x, v, seg.tau[k], float(h[k]))
            out[k + 1] = v
    return out


def validation_error(lp: Lumped, segs: Sequence[Segment]) -> float:
    """The paper's ``e = mean|v_model − v_p|`` (§II), each segment simulated from its first
    logged velocity on its logged thrust."""
    err = [np.abs(simulate(lp, s, s.v[0]) - s.v) for s in segs]
    return float(np.mean(np.concatenate(err)))


# ---- stage 1: equation error through a state-variable filter --------------------------------


def svf(u: Array, t: Array, lam: float) -> tuple[Array, Array]:
    """``F u`` and ``s F u`` for ``F(s) = λ²/(s+λ)²``, from rest, by the trapezoidal rule."""
    a = np.array([[0.0, 1.0], [-lam * lam, -2.0 * lam]])
    b = np.array([0.0, lam * lam])
    y = np.zeros((u.size, 2))
    s = np.zeros(2)
    eye = np.eye(2)
    cache: dict[float, tuple[Array, Array]] = {}
    for k in range(u.size - 1):
        hk = float(t[k + 1] - t[k])
        if hk not in cache:
            inv = np.linalg.inv(eye - 0.5 * hk * a)
            cache[hk] = (inv @ (eye + 0.5 * hk * a), inv @ (0.5 * hk * b))
        ad, bd = cache[hk]
        s = ad @ s + bd * (u[k] + u[k + 1])
        y[k + 1] = s
    return y[:, 0], y[:, 1]


def fit_svf(segs: Sequence[Segment], lam: float = 2.0) -> Array:
    """Equation-error least squares of eq. (3) on SVF-filtered signals: ``[m, d_q, d_l, b]``."""
    rows, rhs = [], []
    for s in segs:
        # τ is held over a tick: the trapezoid needs its value at both ends of the interval.
        tau_held = np.concatenate([[s.tau[0]], s.tau[:-1]])
        fv, sfv = svf(s.v, s.t, lam)
        fq, _ = svf(s.v * np.abs(s.v), s.t, lam)
        f1, _ = svf(np.ones_like(s.v), s.t, lam)
        ft, _ = svf(tau_held, s.t, lam)
        skip = min(s.t.size - 1, int(np.searchsorted(s.t, s.t[0] + 1.0 / lam)))
        rows.append(np.column_stack([sfv, fq, fv, f1])[skip:])
        rhs.append(ft[skip:])
    a = np.concatenate(rows)
    y = np.concatenate(rhs)
    norms = np.linalg.norm(a, axis=0)
    norms[norms == 0] = 1.0
    theta, *_ = np.linalg.lstsq(a / norms, y, rcond=None)
    return theta / norms


# ---- stage 2: output error, Levenberg-Marquardt ---------------------------------------------


@dataclass
class Fit:
    """A fitted DOF: lumped Φ = [α, β, μ, ν], its covariance (None: adaptive), notes."""

    phi: Array
    cov: Array | None
    v0: list[float]
    notes: list[str] = field(default_factory=list)
    iterations: int = 0
    spread: Array | None = None

    @property
    def lumped(self) -> Lumped:
        return Lumped(*(np.float64(p) for p in self.phi))


def _residuals_and_jacobian(
    phi: Array, v0: Array, segs: Sequence[Segment], free: Array, want_j: bool = True
) -> tuple[Array, Array | None]:
    """Stacked ``v_model − v_p`` and its Jacobian in [free Φ entries, v0 per segment]."""
    nf = int(free.sum())
    idx = np.flatnonzero(free)
    res, jac = [], []
    for si, s in enumerate(segs):
        cols = nf + 1 if want_j else 0
        p = np.tile(phi[:, None], (1, cols + 1))
        v0s = np.full(cols + 1, v0[si])
        steps = np.zeros(cols)
        if want_j:
            for c, j in enumerate(idx):
                steps[c] = 1e-7 * max(abs(phi[j]), 1e-6 * _scale(phi, j))
                p[j, c + 1] += steps[c]
            steps[nf] = 1e-7 * max(abs(v0[si]), 1e-4)
            v0s[nf + 1] += steps[nf]
        sim = simulate(Lumped(p[0], p[1], p[2], p[3]), s, v0s)
        r = sim[:, 0] - s.v
        res.append(r)
        if want_j:
            block = np.zeros((s.t.size, nf + len(segs)))
            d = (sim[:, 1:] - sim[:, :1]) / steps
            block[:, :nf] = d[:, :nf]
            block[:, nf + si] = d[:, nf]
            jac.append(block)
    r = np.concatenate(res)
    return r, (np.concatenate(jac) if want_j else None)


def _scale(phi: Array, j: int) -> float:
    # A zero entry (μ of a vehicle without linear drag) still needs a finite-difference step.
    return float(np.max(np.abs(phi))) if np.any(phi) else 1.0


def _levenberg_marquardt(
    phi: Array, segs: Sequence[Segment], free: Array, max_iter: int = 60
) -> tuple[Array, Array, int]:
    v0 = np.array([s.v[0] for s in segs], dtype=float)
    nf = int(free.sum())
    r, j = _residuals_and_jacobian(phi, v0, segs, free)
    cost = float(r @ r)
    floor = float(sum(s.v @ s.v for s in segs))  # the cost of the model v = 0
    lam = 1e-3
    it = 0
    while it < max_iter:
        it += 1
        assert j is not None
        norms = np.linalg.norm(j, axis=0)
        norms[norms == 0] = 1.0
        jn = j / norms
        g = jn.T @ r
        hess = jn.T @ jn
        improved = False
        for _ in range(12):
            step = -np.linalg.solve(hess + lam * np.diag(np.diag(hess) + 1e-12), g) / norms
            new_phi = phi.copy()
            new_phi[free] += step[:nf]
            new_v0 = v0 + step[nf:]
            r2, _ = _residuals_and_jacobian(new_phi, new_v0, segs, free, want_j=False)
            c2 = float(r2 @ r2) if np.all(np.isfinite(r2)) else math.inf
            if c2 < cost:
                rel = (cost - c2) / max(cost, 1e-300)
                phi, v0, cost = new_phi, new_v0, c2
                lam = max(lam / 10.0, 1e-12)
                improved = True
                break
            lam *= 10.0
        if not improved:
            break
        r, j = _residuals_and_jacobian(phi, v0, segs, free)
        small_step = np.all(np.abs(step[:nf]) <= 1e-10 * np.maximum(np.abs(phi[free]), 1e-300))
        if rel < 1e-12 or small_step or cost <= 1e-26 * floor:
            break
    return phi, v0, it


def _hac_covariance(r: Array, j: Array, segs: Sequence[Segment]) -> Array:
    """Newey-West covariance of the least-squares estimate with autocorrelated residuals."""
    n, p = j.shape
    jtj_inv = np.linalg.pinv(j.T @ j)
    # Lag: where the residuals' autocorrelation first falls below 0.05, times two.
    rc = r - r.mean()
    f = np.fft.rfft(rc, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[:n]
    ac = ac / ac[0] if ac[0] > 0 else ac
    below = np.flatnonzero(ac < 0.05)
    lag = int(min(2 * (below[0] if below.size else n // 10), n // 4))
    g = j * r[:, None]
    s = g.T @ g
    start = 0
    bounds = []
    for seg in segs:
        bounds.append((start, start + seg.t.size))
        start += seg.t.size
    for lg in range(1, lag + 1):
        w = 1.0 - lg / (lag + 1.0)
        acc = np.zeros((p, p))
        for a, b in bounds:
            if b - a > lg:
                acc += g[a + lg : b].T @ g[a : b - lg]
        s += w * (acc + acc.T)
    return jtj_inv @ s @ jtj_inv


def fit_lsq(segs: Sequence[Segment], lam: float = 2.0) -> Fit:
    """Output-error least squares from the SVF start; ``d_q, d_l ≥ 0`` by an active set.

    Raises:
        IdentifyError: the equation-error start has no positive mass, or the fit fails.
    """
    psi0 = fit_svf(segs, lam)
    notes: list[str] = []
    if not psi0[0] > 0:
        raise IdentifyError(
            f"the data do not fit eq. (3): the least-squares mass is {psi0[0]:.4g} (must be > 0)"
        )
    d_q0, d_l0 = max(psi0[1], 0.0), max(psi0[2], 0.0)
    phi = np.array([1.0 / psi0[0], -d_q0 / psi0[0], -d_l0 / psi0[0], -psi0[3] / psi0[0]])
    free = np.ones(4, dtype=bool)
    total_it = 0
    for _ in range(3):
        phi, v0, it = _levenberg_marquardt(phi, segs, free)
        total_it += it
        # eq. (3): d_q, d_l ≥ 0, i.e. β, μ ≤ 0; an entry beyond it is held at the bound.
        over = [j for j in (1, 2) if free[j] and phi[j] > 0]
        if not over:
            break
        for j in over:
            name = "d_q" if j == 1 else "d_l"
            notes.append(f"{name} came out negative; held at 0 (eq. 3 needs {name} >= 0)")
            phi[j] = 0.0
            free[j] = False
    if not phi[0] > 0 or not np.all(np.isfinite(phi)):
        raise IdentifyError(f"the output-error fit failed (Φ = {phi})")
    r, j = _residuals_and_jacobian(phi, v0, segs, free)
    assert j is not None
    cov_free = _hac_covariance(r, j, segs)
    cov = np.zeros((4, 4))
    idx = np.flatnonzero(free)
    cov[np.ix_(idx, idx)] = cov_free[: idx.size, : idx.size]
    return Fit(phi, cov, [float(x) for x in v0], notes, total_it)


# ---- the adaptive identifier ----------------------------------------------------------------


def fit_adaptive(
    segs: Sequence[Segment], passes: int = 30, a: float = 2.0, gamma: float = 2.0
) -> Fit:
    """The stable adaptive identifier (module docstring), ``passes`` times over the data.

    ``a`` [1/s]: observer gain; ``gamma`` [1/s]: adaptation gain on the normalised regressor.
    """
    f_all = np.concatenate([_interval_regressor(s) for s in segs])
    scale = np.sqrt(np.mean(f_all**2, axis=0))
    scale[scale == 0] = 1.0
    # Normalised: Φ'_j = Φ_j s_j [accel] and g = f / s (dimensionless), so that
    # Γ_j = gamma a / s_j²: the loop s² + a s + gamma a |g|² has the same speed in every DOF.
    phi_n = np.zeros(4)
    history: list[Array] = []
    for p in range(passes):
        last = p == passes - 1
        for s in segs:
            g = _interval_regressor(s) / scale
            v_hat = float(s.v[0])
            h = np.diff(s.t)
            for k in range(s.t.size - 1):
                dv = v_hat - s.v[k]
                gk = g[k]
                # Normalised step: the discrete gradient law stays stable for any gain.
                hk = float(h[k])
                rate = gamma * a / (1.0 + gamma * a * hk * hk * float(gk @ gk))
                phi_n = phi_n - hk * rate * gk * dv
                # Projection onto eq. (3)'s set (α > 0; β, μ ≤ 0): convex, so V̇ ≤ 0 still holds.
                phi_n[0] = max(phi_n[0], 1e-9 * scale[0])
                phi_n[1] = min(phi_n[1], 0.0)
                phi_n[2] = min(phi_n[2], 0.0)
                v_hat = v_hat + hk * (float(phi_n @ gk) - a * dv)
                if last:
                    history.append(phi_n / scale)
    hist = np.array(history)
    phi = hist.mean(axis=0)
    spread = hist.std(axis=0)
    notes = ["adaptive: mean of the estimate over the last pass; spread = its std, not a CI"]
    if not phi[0] > 0:
        raise IdentifyError(f"the adaptive identifier did not converge to a positive mass ({phi})")
    return Fit(phi, None, [float(s.v[0]) for s in segs], notes, passes, spread)


def _interval_regressor(s: Segment) -> Array:
    """``f = [τ, v|v|, v, 1]`` of eq. (6) averaged over each tick (N-1 rows): τ is held, the
    velocity terms by the trapezoid, so ``v[k+1] − v[k] = h Φᵀ f[k]`` to O(h³) and the
    discrete identifier is not biased by its own step."""
    q = s.v * np.abs(s.v)
    return np.column_stack(
        [s.tau[:-1], 0.5 * (q[1:] + q[:-1]), 0.5 * (s.v[1:] + s.v[:-1]), np.ones(s.v.size - 1)]
    )


# ---- result ---------------------------------------------------------------------------------


def physical_covariance(phi: Array, cov: Array) -> Array:
    """Delta method, Table II: ``m = 1/α, d_q = −β/α, d_l = −μ/α, b = −ν/α``."""
    al, be, mu, nu = phi
    jac = np.array(
        [
            [-1.0 / al**2, 0, 0, 0],
            [be / al**2, -1.0 / al, 0, 0],
            [mu / al**2, 0, -1.0 / al, 0],
            [nu / al**2, 0, 0, -1.0 / al],
        ]
    )
    return jac @ cov @ jac.T


def identify_dof(
    segs: Sequence[Segment],
    dof: str,
    method: str = "lsq",
    holdout: float = 0.25,
    sat_fraction: float | None = None,
) -> dict[str, Any]:
    """Identify one DOF; the result dict of ``--json`` (physical and lumped parameters, CIs,
    ``e`` on the fitting and the held-out data).

    Raises:
        IdentifyError: the data cannot give a model (the message says why).
    """
    check_data(segs, dof, sat_fraction)
    fit_part, held = [], []
    for s in segs:
        f, h = s.split(holdout)
        fit_part.append(f)
        if h is not None:
            held.append(h)
    check_data(fit_part, dof)
    if method == "lsq":
        fit = fit_lsq(fit_part)
    elif method == "adaptive":
        fit = fit_adaptive(fit_part)
    else:
        raise IdentifyError(f"unknown method {method!r} (lsq or adaptive)")
    if not (
        fit.phi[0] > 0 and fit.phi[1] <= 0 and fit.phi[2] <= 0 and np.all(np.isfinite(fit.phi))
    ):
        raise IdentifyError(f"{dof}: the {method} fit is not a model of eq. (3): Φ = {fit.phi}")
    phys = lumped_to_physical(*fit.phi)
    psi = np.array([phys.m, phys.d_q, phys.d_l, phys.b], dtype=float) + 0.0  # no -0.0
    params: dict[str, Any] = {}
    lumped: dict[str, Any] = {}
    pcov = physical_covariance(fit.phi, fit.cov) if fit.cov is not None else None
    for k, name in enumerate(("m", "d_q", "d_l", "b")):
        entry: dict[str, Any] = {"value": float(psi[k]), "unit": UNITS[dof][name]}
        if pcov is not None:
            sd = math.sqrt(max(pcov[k, k], 0.0))
            entry["std"] = sd
            entry["ci95"] = [float(psi[k] - 1.96 * sd), float(psi[k] + 1.96 * sd)]
        params[name] = entry
    for k, name in enumerate(("alpha", "beta", "mu", "nu")):
        entry = {"value": float(fit.phi[k])}
        if fit.cov is not None:
            sd = math.sqrt(max(fit.cov[k, k], 0.0))
            entry["std"] = sd
            entry["ci95"] = [float(fit.phi[k] - 1.96 * sd), float(fit.phi[k] + 1.96 * sd)]
        if fit.spread is not None:
            entry["spread"] = float(fit.spread[k])
        lumped[name] = entry
    lp = fit.lumped
    return {
        "dof": dof,
        "method": method,
        "params": params,
        "lumped": lumped,
        "e_fit": validation_error(lp, fit_part),
        "e_holdout": validation_error(lp, held) if held else None,
        "samples": int(sum(s.t.size for s in segs)),
        "seconds": float(sum(s.seconds for s in segs)),
        "held_out_s": float(sum(s.seconds for s in held)),
        "segments": len(segs),
        "iterations": fit.iterations,
        "notes": fit.notes,
    }


def identify_logs(
    paths: Sequence[str | Path],
    dofs: Sequence[str] | None = None,
    method: str = "lsq",
    holdout: float = 0.25,
    allocator: Any = None,
    progress: Callable[[float, str], object] | None = None,
    velocity: str = "positions",
    window_s: float = SMOOTH_S,
) -> dict[str, dict[str, Any]]:
    """Identify every DOF in ``dofs`` (default: every DOF enabled somewhere in the logs) from
    the run logs ``paths``; each file is its own trial. ``allocator``: a
    :class:`rovd.control.allocation.Allocator` to take the thrust from the logged currents.
    ``progress``: told the number of DOFs fitted so far and the one being fitted;
    ``velocity``, ``window_s``: see :func:`segments_from_log`.

    Raises:
        IdentifyError: a log cannot be read, or a requested DOF cannot be identified.
    """
    from rovd.analysis.report import read_log

    logs = []
    for p in paths:
        try:
            logs.append((str(p), read_log([p])))
        except (OSError, ValueError) as e:
            raise IdentifyError(f"{p}: {e}") from e
    if dofs is None:
        dofs = [
            d
            for d in DOFS
            if any(
                f"{d}_en" in lg and np.any(np.asarray(lg[f"{d}_en"], float) > 0) for _, lg in logs
            )
        ]
        if not dofs:
            raise IdentifyError("no DOF was enabled in these logs")
    out = {}
    for k, d in enumerate(dofs):
        if progress is not None:
            progress(k, f"fitting {d}")
        segs: list[Segment] = []
        sat_on, n_on = 0, 0
        for name, lg in logs:
            thrust = thrust_from_currents(lg, allocator) if allocator is not None else None
            segs += segments_from_log(lg, d, name, thrust, velocity, window_s)
            if f"{d}_en" in lg:
                on = np.asarray(lg[f"{d}_en"], float) > 0
                n_on += int(on.sum())
                if f"{d}_sat" in lg:
                    sat_on += int((on & (np.asarray(lg[f"{d}_sat"], float) > 0)).sum())
        out[d] = identify_dof(segs, d, method, holdout, sat_on / n_on if n_on else None)
        out[d]["velocity"] = velocity if velocity == "estimate" else f"positions, {window_s:g} s"
    return out


def fragment_toml(results: dict[str, dict[str, Any]], header: str = "") -> str:
    """A TOML overlay for the vehicle config: ``[vehicle.model.xN]`` with m, d_q, d_l, b (the
    physical form of eq. 3, as ``config/jhurov.toml`` writes it)."""
    lines = [f"# {ln}" for ln in header.splitlines()] if header else []
    for d, r in results.items():
        p = r["params"]
        e = r["e_holdout"] if r["e_holdout"] is not None else r["e_fit"]
        lines.append(f"\n[vehicle.model.{d}]   # {r['method']}, e = {e:.4g}")
        for name in ("m", "d_q", "d_l", "b"):
            lines.append(f"{name} = {p[name]['value']!r}")
    return "\n".join(lines).lstrip("\n") + "\n"


def format_table(results: dict[str, dict[str, Any]]) -> str:
    lines = [f"{'DOF':<4} {'m':>22} {'d_q':>22} {'d_l':>22} {'b':>20} {'e_fit':>9} {'e_held':>9}"]
    for d, r in results.items():
        cells = []
        for name in ("m", "d_q", "d_l", "b"):
            p = r["params"][name]
            sd = p.get("std")
            cells.append(
                f"{p['value']:.4g} ± {1.96 * sd:.2g}" if sd is not None else f"{p['value']:.4g}"
            )
        eh = r["e_holdout"]
        lines.append(
            f"{d:<4} {cells[0]:>22} {cells[1]:>22} {cells[2]:>22} {cells[3]:>20} "
            f"{r['e_fit']:9.4g} {(f'{eh:9.4g}' if eh is not None else '        -')}"
        )
        lu = r["lumped"]
        lines.append(
            "     Table II: "
            + ", ".join(f"{k} = {lu[k]['value']:.4g}" for k in ("alpha", "beta", "mu", "nu"))
        )
        for note in r["notes"]:
            lines.append(f"     note: {note}")
    lines.append("(± 95 % confidence; e = mean|v_model - v_p| [m/s | rad/s], §II)")
    return "\n".join(lines)


def add_parser(sub: argparse._SubParsersAction) -> None:
    from rovd.cli.common import HelpFormatter, exit_help
    from rovd.cli.progress import add_quiet

    p = sub.add_parser(
        "identify",
        help="fit the plant model (eq. 3) per DOF from run logs",
        description="Fit the plant model (eq. 3) per DOF from run logs.",
        epilog=exit_help(e0="done", e2="bad option or config, unreadable log, no fit"),
        formatter_class=HelpFormatter,
    )
    p.add_argument("log", nargs="+", help="run logs (CSV, MCAP or Parquet), each one trial")
    p.add_argument("--dof", help="DOFs to identify, e.g. x1 or x1,x3 (default: every enabled)")
    p.add_argument(
        "--method",
        choices=("lsq", "adaptive"),
        default="lsq",
        help="output-error least squares or the stable adaptive identifier",
    )
    p.add_argument(
        "--holdout", type=float, default=0.25, help="held-out end of each segment (fraction)"
    )
    p.add_argument(
        "--config",
        help="vehicle config: thrust from the logged currents and its k_t and geometry "
        "(default: the logged force, saturated ticks left out)",
    )
    p.add_argument(
        "--velocity",
        choices=VELOCITY_SOURCES,
        default="positions",
        help="positions: zero-phase derivative of the logged positions; estimate: "
        "the daemon's causal estimate xN_v (lags, biasing the drag low)",
    )
    p.add_argument("--smooth", type=float, default=SMOOTH_S, help="zero-phase velocity window [s]")
    p.add_argument("--json", action="store_true", help="print the fits as JSON")
    p.add_argument("--out", help="write the [vehicle.model.xN] overlay TOML here (default: none)")
    add_quiet(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    dofs = args.dof.split(",") if args.dof else None
    if dofs is not None and (bad := [d for d in dofs if d not in DOFS]):
        print(f"rovd identify: unknown DOF {', '.join(bad)} (x1..x4)", file=sys.stderr)
        return 2
    if not 0.0 <= args.holdout < 1.0:
        print("rovd identify: --holdout must be in [0, 1)", file=sys.stderr)
        return 2
    if not (math.isfinite(args.smooth) and args.smooth > 0):
        print("rovd identify: --smooth must be a time > 0 s", file=sys.stderr)
        return 2
    allocator = None
    if args.config:
        from rovd.cli.common import config_error
        from rovd.config import ConfigError, load_config
        from rovd.control.allocation import Allocator

        try:
            allocator = Allocator(load_config(args.config).thrusters)
        except (ConfigError, OSError, ValueError) as e:
            return config_error("rovd identify", e)
    from rovd.cli.progress import Progress

    prog = Progress("rovd identify", len(dofs) if dofs else None, "DOFs fitted", quiet=args.quiet)
    now = {"done": 0.0, "note": "reading the logs"}

    def on_progress(done: float, note: str) -> None:
        now.update(done=done, note=note)
        prog.update(done, note)

    try:  # a fit can take a while: a line a second from a thread, the fit's own in between
        with prog.follow(lambda: now["done"], lambda: str(now["note"])):
            results = identify_logs(
                args.log,
                dofs,
                args.method,
                args.holdout,
                allocator,
                on_progress,
                args.velocity,
                args.smooth,
            )
    except IdentifyError as e:
        print(f"rovd identify: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps({"dofs": results}, indent=2))
    else:
        print(format_table(results))
    if args.out:
        header = f"rovd identify --method {args.method}: {' '.join(map(str, args.log))}"
        Path(args.out).write_text(fragment_toml(results, header))
        print(f"model overlay written to {args.out}", file=sys.stderr)
    return 0
