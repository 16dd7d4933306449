"""The gains a DOF may run with: a stability region from the model, the loop and the thrust.

The one owner of the rule; a config's gains are judged by it in :mod:`.gain_region`.
Per DOF, linearised about station keeping, the plant of eq. (3) is ``m v̇ = τ − d_l v``
(quadratic drag has no slope at v = 0, so a vehicle holding station gets no damping from it:
the worst case) and the law of eq. (8), ``τ = kp Δx + kd Δv``, closes the loop through

* the control loop: τ is held over a period ``T = 1/control.rate_hz`` (zero-order hold) and,
  conservatively, applied one tick after the state it was computed from (compute and bus
  transport; the lock-step bench has no such delay, a real bus up to one tick);
* the estimator: Δx, Δv are not measured every tick but come from the DOF's Kalman filter
  (``rovd.estimation.velocity``), updated at the sensor's fix rate
  (``estimation.kalman.<dof>.fix_rate_hz``: SHARPS 10 Hz, depth 8 Hz, heading 20 Hz) with
  its steady-state gain ``K`` and extrapolated (constant acceleration) to each tick between
  fixes (x3 on the Paroscientific: the position is the §IV-A Butterworth depth advanced by
  the velocity estimate over its lag, as ``Estimator`` does). The filter does not know τ: a
  force shows in the estimate only at the next fix.

Adaptation (eqs. 23/29/32) with the regressor X frozen is more feedback of the same kind:
``d/dt (Ψ̃ᵀX) = XᵀΓX (Δv + ε Δx)``, so it adds ``g = Σ γ_i X_i²`` to kp (and ``ε g`` as an
integral gain). Its forward-Euler step per tick is ``Σ γ_i X_i² T`` in force per velocity
error, ``g T²/m`` as Jury's ``a``: bound 1 is checked with kp + g and the quadratic drag
linearised there, ``d = d_l + 2 d_q |v_d|``, at phases of the DOF's trajectory and of the
bumpless approach (``regressor_phases``); bound 2 with the rest value g = γ_b and ki = ε γ_b.
The estimator-loop test at every phase is not applied: X peaks for a fraction of a period, the
frozen analysis is then far too strict (it refuses the paper's own §V-F case, x3 at 0.5 m and
0.785 rad/s with Table VII's Γ) and saturation freezes the adaptation anyway.

Bounds, each named in a refusal (``Bound``):

1. ``loop_rate`` (Jury, closed form): with perfect state every tick, the sampled loop
   ``m ẍ = τ`` with a one-tick delay has the characteristic polynomial
   ``z³ − 2z² + (1 + a/2 + b) z + (a/2 − b)``, ``a = kp T²/m``, ``b = kd T/m``. Jury's
   conditions: P(1) = a > 0, −P(−1) = 4 + 2b > 0, ``|a/2 − b| < 1`` and
   ``1 − (a/2 − b)² > |b − 3a/2 − 1|``; for small a, ``kd T/m < 1`` and
   ``3a/2 < b``. A necessary outer bound (at 100 Hz, kd < 26 600 N s/m in surge): the
   estimator's bound below is far inside it for kp, kd; for the adaptation it is the one.
2. ``estimator_loop``: the same loop with the estimator in it, a linear periodic system whose
   map over one fix period (``N`` ticks) is the monodromy matrix Φ; stable iff its spectral
   radius ρ(Φ) < 1 (Jury's test on det(zI − Φ), done numerically). At Table VI's surge gains
   ρ = 0.983 and the critical factor on (kp, kd) is 1.22; Table XI's sets C and D (ρ = 1.03,
   1.08) are outside, and on the lock-step bench they hold station in a limit cycle at the
   thrust limits (10 % and 64 % of ticks saturated), as the linear model says.
3. ``thrust_noise``: the force the fixes' own noise makes in the closed loop (σ of a fix from
   ``estimation.kalman.<dof>.meas_sigma``, white), 3 σ at its worst tick between fixes, from
   the steady state of ``P = Φ P Φᵀ + σ² G Gᵀ`` (G: where a fix enters the estimates), at
   most half the force the thrusters give the DOF in either direction (``tau_max_per_dof``
   over a box each thruster can push both ways): gains that would only chatter between the
   thrust limits on sensor noise are out, and half the force is left for the feedforward, the
   buoyancy and the disturbances. Open loop this would be ``3 √((kp σ_x)² + (kd σ_v)²)``;
   closed, it also grows without bound towards the edge of bound 2, where a lightly damped
   loop rings on noise: on the lock-step bench heave at kp = 2700 (inside bound 2 with its
   margin) saturated on 3 % of ticks in bursts, at the 1300 this bound allows on none.
4. ``eps_step``: ``ε T ≤ 0.1``, the εANL weight of Δx moves the adaptation's error signal by
   at most a tenth per tick.

Margin ``GAIN_MARGIN`` = 1.1: bounds 1 and 2 must hold with kp, kd and g all raised by it, i.e.
with the true ``k_t / m`` up to 10 % above the model's (the static thrust model of §IV has no
dynamical characterisation; m includes an identified added mass). It cannot be larger without
refusing the paper's own surge gains (Table VI), 1/1.22 of the bench estimator's bound. Pure:
no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from rovd.estimation.butterworth import Butterworth2
from rovd.estimation.motion import tau_max_per_dof
from rovd.estimation.velocity import KalmanVelocity

if TYPE_CHECKING:
    from rovd.config import RovdConfig, TrajectorySpec

GAIN_MARGIN = 1.1  # kp, kd, g raised by this must still be stable (see the module text)
NOISE_SIGMAS = 3.0  # the noise force counted at this many σ ...
NOISE_SHARE = 0.5  # ... must stay within this share of the DOF's force
EPS_STEP = 0.1  # ε·T: the adaptation's position weight per tick
DELAY_TICKS = 1  # τ applied one tick after the state it came from (conservative)
ArrayLikeF = float | np.ndarray
_PHASES = 9  # points on a quarter period of a sinusoid (|v_d| and |a_d| are symmetric)


@dataclass(frozen=True, slots=True)
class DofLoop:
    """What the region of one DOF depends on.

    m [kg | kg m²/rad], d_q, d_l: eq. (3); period [s]: the control loop's; fix_period [s]: the
    DOF's sensor; gain: the Kalman filter's steady-state gain (p, v, a) per unit innovation;
    sigma_x [m | rad], sigma_v [m/s | rad/s]: its steady-state σ; meas_sigma [m | rad]: a
    fix's σ; tau_lim [N | N m]: the force
    the thrusters give in either direction; butterworth: ``(b, a, lag_s)`` of the §IV-A depth
    filter when the position is the filtered depth advanced by the velocity estimate over
    ``lag_s`` and the fix's age (x3 with ``depth_position = "butterworth"``), else None.
    """

    m: float
    d_q: float
    d_l: float
    period: float
    fix_period: float
    gain: tuple[float, float, float]
    sigma_x: float
    sigma_v: float
    tau_lim: float
    meas_sigma: float = 0.0
    butterworth: tuple[tuple[float, float, float], tuple[float, float, float], float] | None = None

    @property
    def ticks_per_fix(self) -> int:
        """Ticks between two fixes, rounded up (a longer extrapolation is the less stable)."""
        return max(1, math.ceil(self.fix_period / self.period - 1e-9))


@dataclass(frozen=True, slots=True)
class Bound:
    """A violated bound: ``name`` (loop_rate, estimator_loop, thrust_noise, eps_step), ``value`` and
    ``limit`` in the bound's own measure, and ``message`` for an operator."""

    name: str
    value: float
    limit: float
    message: str


@lru_cache(maxsize=64)
def kalman_steady_state(
    jerk_psd: float, meas_sigma: float, fix_period: float
) -> tuple[tuple[float, float, float], float, float]:
    """``(gain, sigma_x, sigma_v)`` of the DOF's filter in steady state: the filter itself
    (``KalmanVelocity``) fed fixes at ``fix_period`` until its covariance settles; the gain is
    its response to a small innovation (the covariance does not depend on the data)."""
    k = KalmanVelocity(jerk_psd, meas_sigma)
    t = 0.0
    for _ in range(200):  # well past settling: the filter's time constant is a few fixes
        k.update(t, 0.0)
        t += fix_period
    sigma_x, sigma_v = k.sigma
    y = 1e-3 * meas_sigma  # far inside the gate
    k.update(t, y)
    return (k.p / y, k.v / y, k.a / y), sigma_x, sigma_v


def dof_loop(cfg: RovdConfig, dof: str) -> DofLoop:
    """The ``DofLoop`` of ``dof`` from a config: Table III model, control rate, Kalman settings
    (the KVH's σ when it is the heading source) and the thrusters (``tau_max_per_dof`` of
    ``rovd.estimation.motion`` over ``configuration_matrix``)."""
    from rovd.config.thrusters import configuration_matrix  # the thruster geometry's owner

    model = cfg.vehicle.model[dof]  # type: ignore[index]
    kal = cfg.estimation.kalman[dof]  # type: ignore[index]
    sigma = cfg.estimation.meas_sigma(dof)  # the heading source's noise its floor (suite's)
    fix_period = 1.0 / cfg.estimation.fix_rate(dof)
    gain, sx, sv = kalman_steady_state(kal.jerk_psd, sigma, fix_period)
    units = cfg.thrusters.unit
    if units:
        # Each thruster at the smaller of its two limits, both ways: the force of the weaker
        # direction, which a chattering DOF hits first.
        push = [min(u.f_max, -u.f_min) for u in units]
        row = configuration_matrix(units)[("x1", "x2", "x3", "x4").index(dof)]
        tau_lim = tau_max_per_dof([row], push, [-p for p in push])[0]
    else:
        tau_lim = math.inf
    est, bw = cfg.estimation, None
    if dof == "x3" and est.depth_source == "paro" and est.depth_position == "butterworth":
        f = Butterworth2(est.depth_filter.cutoff_hz, est.depth_filter.sample_rate_hz)
        bw = (f.b, f.a, f.group_delay_s)
    return DofLoop(
        m=float(model.m),  # type: ignore[arg-type]
        d_q=float(model.d_q),  # type: ignore[arg-type]
        d_l=float(model.d_l),  # type: ignore[arg-type]
        period=1.0 / cfg.control.rate_hz,
        fix_period=fix_period,
        gain=gain,
        sigma_x=sx,
        sigma_v=sv,
        tau_lim=tau_lim,
        meas_sigma=sigma,
        butterworth=bw,
    )


def regressor_phases(
    spec: TrajectorySpec | None, move_limits: tuple[float, float]
) -> list[tuple[float, float]]:
    """``(|a_d|, |v_d|)`` at the phases of a trajectory where the region is checked: a
    sinusoid's quarter period; a hold's rest; a move's (and the bumpless approach's, within
    ``move_limits`` = (v_max, a_max)) start, end of acceleration and cruise."""
    v_m, a_m = move_limits
    points = [(0.0, 0.0), (a_m, 0.0), (a_m, v_m), (0.0, v_m)]  # the approach to any reference
    kind = getattr(spec, "kind", "hold")
    if kind == "sinusoid":
        amp, w = spec.amplitude, spec.omega  # type: ignore[union-attr]
        for k in range(_PHASES):
            phi = 0.5 * math.pi * k / (_PHASES - 1)
            points.append((amp * w * w * math.cos(phi), amp * w * math.sin(phi)))
    elif kind == "move":
        v, a = spec.v_max, spec.a_max  # type: ignore[union-attr]
        points += [(a, 0.0), (a, v), (0.0, v)]
    return points


def adaptation_gain(gamma: Sequence[float], a_d: float, v_d: float) -> float:
    """``g = XᵀΓX`` [N/m | N m/rad] at ``X = [a_d, v_d|v_d|, v_d, 1]`` (eqs. 21/27): the
    position gain the adaptation adds with X frozen (module text)."""
    x = (a_d, v_d * abs(v_d), v_d, 1.0)
    return float(sum(g * xi * xi for g, xi in zip(gamma, x, strict=True)))


def _loop_maps(loop: DofLoop, kp, kd, g, ki, d, delay: int):
    """The linear periodic loop over one fix period, batched over the gains (broadcast):
    ``(shape, phi, before, rows, noise)`` with ``phi`` the monodromy matrix Φ (from just after
    a fix to just after the next), ``before[j]`` the map from just after the fix to tick j,
    ``rows[j]`` the force computed at tick j as a row on that state, ``noise`` the column a
    fix's measurement noise enters by. State: true x, v; the filter's p, v, a at its last fix;
    the integral; the force in flight; the depth filter's two states and its output at the
    last fix (dead without ``loop.butterworth``)."""
    damp = loop.d_l if d is None else d
    arrays = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (kp, kd, g, ki, damp)))
    shape = arrays[0].shape
    kp_a, kd_a, g_a, ki_a, d_a = (a.ravel() for a in arrays)
    m, t = loop.m, loop.period
    # Exact zero-order hold of m v̇ = u − d v over one tick (d → 0: the double integrator).
    small = d_a * t / m < 1e-9
    ds = np.where(small, 1.0, d_a)
    al = np.where(small, 1.0, np.exp(-d_a * t / m))
    bv = np.where(small, t / m, (1 - al) / ds)
    xv = np.where(small, t, (1 - al) * m / ds)
    bx = np.where(small, t * t / (2 * m), (t - xv) / ds)
    n, batch = 10, kp_a.size
    X, V, E, Z, U, B1, B2, Y = 0, 1, slice(2, 5), 5, 6, 7, 8, 9  # state indices
    bw = loop.butterworth
    phi = np.broadcast_to(np.eye(n), (batch, n, n)).copy()
    before, rows = [], []
    a = np.zeros((batch, n, n))
    a[:, X, X], a[:, X, V], a[:, V, V] = 1.0, xv, al
    a[:, E, E] = np.eye(3)
    a[:, Z, Z] = ki_a > 0  # no integral: a dead state, not an eigenvalue of 1
    if bw is not None:  # the filter's states hold between fixes
        a[:, B1, B1] = a[:, B2, B2] = a[:, Y, Y] = 1.0
    for j in range(loop.ticks_per_fix):
        h = j * t
        vh = np.zeros(n)
        vh[E] = (0.0, 1.0, h)  # the filter's velocity extrapolated h past the fix
        xh = np.zeros(n)
        if bw is None:
            xh[E] = (1.0, h, 0.5 * h * h)  # its position likewise
        else:  # the filtered depth advanced by the velocity over the lag and the fix's age
            xh[Y] = 1.0
            xh += (bw[2] + h) * vh
        u = -(kp_a + g_a)[:, None] * xh - kd_a[:, None] * vh
        u[:, Z] = -ki_a
        before.append(phi)
        rows.append(u)
        step = a.copy()
        step[:, Z, :] += t * xh
        if delay:
            step[:, X, U], step[:, V, U] = bx, bv
            step[:, U, :] = u
        else:
            step[:, X, :] += bx[:, None] * u
            step[:, V, :] += bv[:, None] * u
        phi = step @ phi
    hn = loop.ticks_per_fix * t
    f = np.array([[1.0, hn, 0.5 * hn * hn], [0.0, 1.0, hn], [0.0, 0.0, 1.0]])
    k = np.asarray(loop.gain)
    fix = np.eye(n)
    fix[E, E] = f - np.outer(k, f[0])
    fix[E, X] = k
    if bw is not None:  # one sample of the true depth through the filter (transposed DF II)
        (b0, b1, b2), (_, a1, a2) = bw[0], bw[1]
        y = np.zeros(n)
        y[X], y[B1] = b0, 1.0
        fix[Y] = y
        fix[B1] = -a1 * y
        fix[B1, X] += b1
        fix[B1, B2] += 1.0
        fix[B2] = -a2 * y
        fix[B2, X] += b2
    noise = fix[:, X].copy()
    noise[X] = 0.0  # the fix's noise enters the estimates, not the vehicle
    return shape, fix @ phi, before, rows, noise


def loop_radius(
    loop: DofLoop,
    kp: ArrayLikeF,
    kd: ArrayLikeF,
    g: ArrayLikeF = 0.0,
    ki: ArrayLikeF = 0.0,
    d: ArrayLikeF | None = None,
    delay: int = DELAY_TICKS,
) -> np.ndarray:
    """ρ(Φ): the spectral radius of the estimator-in-the-loop map over one fix period, for
    arrays of gains (broadcast together): kp + g position gain, kd velocity gain, ki integral
    gain (the adaptation's ε g), linear damping ``d`` [kg/s] (default the model's d_l),
    ``delay`` ticks (0 or 1) between the state and its force."""
    shape, phi, _, _, _ = _loop_maps(loop, kp, kd, g, ki, d, delay)
    return np.abs(np.linalg.eigvals(phi)).max(axis=-1).reshape(shape)


def noise_force(
    loop: DofLoop, kp: ArrayLikeF, kd: ArrayLikeF, g: ArrayLikeF = 0.0, ki: ArrayLikeF = 0.0
) -> np.ndarray:
    """``NOISE_SIGMAS`` σ of the force [N | N m] the fixes' noise (σ = ``loop.meas_sigma``,
    white) makes in the closed loop, at its worst tick between fixes: the steady state of
    ``P = Φ P Φᵀ + σ² G Gᵀ`` (a discrete Lyapunov equation, summed by doubling), carried to each
    tick. It grows without bound towards the edge of bound 2 (a lightly damped loop rings on
    noise); inf outside it."""
    shape, phi, before, rows, noise = _loop_maps(loop, kp, kd, g, ki, None, DELAY_TICKS)
    stable = np.abs(np.linalg.eigvals(phi)).max(axis=-1) < 1.0
    # P = Σ_k Φ^k Q Φ^kᵀ by doubling (P += A P Aᵀ, A = A²): 2^40 fix periods, far past any
    # decay time a stable loop has.
    p = np.broadcast_to((loop.meas_sigma**2) * np.outer(noise, noise), phi.shape).copy()
    a = np.where(stable[:, None, None], phi, 0.0)
    for _ in range(40):
        p = p + a @ p @ np.swapaxes(a, 1, 2)
        a = a @ a
    batch = phi.shape[0]
    var = np.zeros(batch)
    for t_j, c in zip(before, rows, strict=True):
        w = np.einsum("bi,bij->bj", c, t_j)
        var = np.maximum(var, np.einsum("bi,bij,bj->b", w, p, w))
    out = NOISE_SIGMAS * np.sqrt(np.maximum(var, 0.0))
    return np.where(stable, out, np.inf).reshape(shape)


def jury_ok(loop: DofLoop, kp: ArrayLikeF, kd: ArrayLikeF, d: ArrayLikeF = 0.0) -> np.ndarray:
    """Bound 1 for arrays of gains: Jury's conditions hold with the margin on kp, kd; the
    plant's linear damping ``d`` [kg/s] counted as velocity feedback (without the margin)."""
    a = GAIN_MARGIN * np.asarray(kp, dtype=float) * loop.period**2 / loop.m
    b = (GAIN_MARGIN * np.asarray(kd, dtype=float) + d) * loop.period / loop.m
    a0 = a / 2 - b
    return (a > 0) & (np.abs(a0) < 1.0) & (1.0 - a0 * a0 > np.abs(b - 1.5 * a - 1.0))


def _loop_rate_cases(
    loop: DofLoop, gamma: Sequence[float], phases: Sequence[tuple[float, float]]
) -> tuple[np.ndarray, np.ndarray]:
    """(g, d) per phase: the adaptation's gain and the drag linearised at the phase's speed."""
    rows = {
        (adaptation_gain(gamma, a_d, v_d), loop.d_l + 2.0 * loop.d_q * v_d) for a_d, v_d in phases
    }
    g, d = (np.array(c) for c in zip(*sorted(rows), strict=True))
    return g, d


def _inside(
    loop: DofLoop,
    kp: np.ndarray,
    kd: np.ndarray,
    gamma: Sequence[float],
    eps: float,
    phases: Sequence[tuple[float, float]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per gain pair (arrays): bound 1 holds at every phase, bound 2's ρ, bound 3's force."""
    g, d = _loop_rate_cases(loop, gamma, phases)
    jury = jury_ok(loop, kp[..., None] + g, kd[..., None], d).all(axis=-1)
    g0 = adaptation_gain(gamma, 0.0, 0.0)  # at rest: X = [0, 0, 0, 1]
    m = GAIN_MARGIN
    rho = loop_radius(loop, m * kp, m * kd, m * g0, eps * g0)
    force = noise_force(loop, kp, kd, g0, eps * g0)
    return jury, rho, force, g


def gains_problem(
    loop: DofLoop,
    kp: float,
    kd: float,
    gamma: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    eps: float = 0.0,
    phases: Sequence[tuple[float, float]] = ((0.0, 0.0),),
) -> Bound | None:
    """The first bound of the module text that ``kp, kd`` with adaptation gains ``gamma``
    (diag Γ for [m, d_q, d_l, b]) and ``eps`` break on a trajectory with ``phases``
    ((|a_d|, |v_d|), ``regressor_phases``), or None. Pass zeros for Γ, ε of a law that does
    not adapt (``rovd.control.gain_region`` does, through ``adaptation_of``)."""
    jury, rho, force, g = _inside(loop, np.array([kp]), np.array([kd]), gamma, eps, phases)
    if not jury[0]:
        b = kd * loop.period / loop.m
        adapt = f", the adaptation's g up to {g.max():.3g}" if g.max() > 0 else ""
        return Bound(
            "loop_rate",
            GAIN_MARGIN * b,
            1.0,
            f"kp = {kp:g}, kd = {kd:g}{adapt}: kd·T/m = {b:.3g} at {1 / loop.period:g} Hz "
            f"fails Jury's conditions of the sampled loop with a {GAIN_MARGIN:g}x margin "
            f"(kd·T/m below {1 / GAIN_MARGIN:.3g}, kd above 1.5 (kp + g) T)",
        )
    if rho[0] >= 1.0:
        return Bound(
            "estimator_loop",
            float(rho[0]),
            1.0,
            f"kp = {kp:g}, kd = {kd:g}: the loop through the {1 / loop.fix_period:g} Hz "
            f"estimator is not stable with a {GAIN_MARGIN:g}x margin (spectral radius "
            f"{rho[0]:.4f} >= 1 per fix)",
        )
    limit = NOISE_SHARE * loop.tau_lim
    if force[0] > limit:
        return Bound(
            "thrust_noise",
            float(force[0]),
            limit,
            f"kp = {kp:g}, kd = {kd:g} turn the fixes' noise (σ = {loop.meas_sigma:.3g}) "
            f"into a force of {force[0]:.3g} ({NOISE_SIGMAS:g} σ, closed loop), above "
            f"{NOISE_SHARE:g} of the {loop.tau_lim:.3g} the thrusters give",
        )
    if eps * loop.period > EPS_STEP:
        return Bound(
            "eps_step",
            eps * loop.period,
            EPS_STEP,
            f"eps = {eps:g}: ε·T = {eps * loop.period:.3g} moves the adaptation's error weight "
            f"by more than {EPS_STEP:g} per tick (eps at most {EPS_STEP / loop.period:g})",
        )
    return None


def gain_limits(
    loop: DofLoop,
    kp: float,
    kd: float,
    gamma: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    eps: float = 0.0,
    phases: Sequence[tuple[float, float]] = ((0.0, 0.0),),
) -> dict[str, float | None]:
    """What an operator sees before a refusal: the largest kp at this kd (``kp_max``) and the
    largest kd at this kp (``kd_max``) inside the region, to ~1 % (None: the gains now are
    outside it), and the margin."""
    limit = NOISE_SHARE * loop.tau_lim

    def scan(kps: np.ndarray, kds: np.ndarray) -> np.ndarray:
        jury, rho, force, _ = _inside(loop, kps, kds, gamma, eps, phases)
        return jury & (rho < 1.0) & (force <= limit)

    def largest(now: float, inside) -> float | None:
        f = np.geomspace(1.0, 1e3, 40)  # factors above the value now
        ok = inside(now * f)
        if not ok[0]:
            return None
        if ok.all():
            return float(now * f[-1])
        top = int(np.argmin(ok))
        fine = np.geomspace(f[top - 1], f[top], 20)
        ok = inside(now * fine)
        return float(now * (fine[-1] if ok.all() else fine[int(np.argmin(ok)) - 1]))

    return {
        "kp_max": largest(kp, lambda x: scan(x, np.full_like(x, kd))),
        "kd_max": largest(kd, lambda x: scan(np.full_like(x, kp), x)),
        "margin": GAIN_MARGIN,
    }
