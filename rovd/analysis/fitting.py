"""The fits of eq. (3) to identification segments (``rovd.analysis.segments``): the model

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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rovd.analysis.segments import Array, IdentifyError, Segment
from rovd.control.model import Lumped, rk4_step

# ---- the model on the log's grid ------------------------------------------------------------


def simulate(lumped: Lumped, seg: Segment, v0: Array | float) -> Array:
    """Eq. (5) by RK4 on ``seg``'s time grid, τ held over each tick; broadcasts over the
    parameters' shape (one column per parameter set). Returns v (len(t), *shape)."""
    shape = np.broadcast(lumped.alpha, lumped.beta, lumped.mu, lumped.nu, np.asarray(v0)).shape
    v = np.broadcast_to(np.asarray(v0, dtype=float), shape).copy()
    x = np.zeros(shape)
    out = np.empty((seg.t.size, *shape))
    out[0] = v
    h = np.diff(seg.t)
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(seg.t.size - 1):
            x, v = rk4_step(lumped, x, v, seg.tau[k], float(h[k]))
            out[k + 1] = v
    return out


def validation_error(lumped: Lumped, segs: Sequence[Segment]) -> float:
    """The paper's ``e = mean|v_model − v_p|`` (§II), each segment simulated from its first
    logged velocity on its logged thrust."""
    err = [np.abs(simulate(lumped, s, s.v[0]) - s.v) for s in segs]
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
