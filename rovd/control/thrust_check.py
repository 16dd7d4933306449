"""Thrust-direction supervision: does the vehicle move the way the allocated thrust says?

Eq. (3) per DOF k, integrated over a window ``[t − W, t]``, says what generalized impulse the
vehicle received:

    y_k = m_k (v_k(t) − v_k(t − W)) + ∫ (d_q,k v_k|v_k| + d_l,k v_k + b_k) dt  =  ∫ τ_k dt,

and the thrusters were asked for ``τ = B f``, so with ``F_j = ∫ f_j dt`` the impulse expected is
``u = B F``. If thruster j delivers ``g_j f_j`` instead of ``f_j`` (``g_j = 1`` healthy, −1 a
thruster that pushes the wrong way while its amplifier reports the right current, 0 a dead one),
the residual ``r = y − u`` is ``(g_j − 1) c_j`` with ``c_j = B[:, j] F_j``, the thruster's
configuration-matrix column scaled by what it pushed. Per thruster the weighted least-squares
fit of that one-fault model (the generalized likelihood ratio of fault isolation) gives

    ĝ_j = 1 + c_jᵀ Σ⁻¹ r / c_jᵀ Σ⁻¹ c_j,     z_j = (ĝ_j − 1) √(c_jᵀ Σ⁻¹ c_j),

its estimate and its standardized shift from healthy. Σ = diag(σ_k²) holds what the impulse
cannot be known better than: the velocity estimate's noise at both ends of the window
(``m_k σ_v,k``, from the estimator's own filter), its lag behind the vehicle (``L |Δτ_k|``: the
ends of the window miss the lag times the force there) and a relative model error ``ρ`` of the
thrust and drag terms (k_t, thrust lag, Table III's drag).

The decision tests "thruster j reversed" (``g_j = −1``) against "healthy" (``g_j = 1``) with
the log-likelihood ratio of the window's residual under the two,

    Λ_j = (‖r‖² − ‖r + 2 c_j‖²)_Σ / 2 = −2 (c_jᵀ Σ⁻¹ r + c_jᵀ Σ⁻¹ c_j) = −2 √D_j (z_j + √D_j),

``D_j = c_jᵀ Σ⁻¹ c_j``: positive only when the motion disagrees in sign with the thrust
(ĝ_j < 0). The thruster with the largest Λ is the most likely reversed one; it is reported
when ``Λ > llr_alarm`` continuously for ``hold_s``. Against noise (z ~ N(0, 1)) that needs
``−z_j > √D_j + llr_alarm / (2 √D_j) ≥ √(2 llr_alarm)`` (5 σ at the default 12.5, at the
least favourable excitation, more for a thruster that pushed harder), while a reversed
thruster gives ``z_j ≈ −2 √D_j``, ``Λ ≈ 2 D_j``, growing with what it pushes. Thrusters with
parallel columns (the JHUROV's two vertical thrusters both give pure heave) cannot be told
apart by any motion; the verdict names them together.

Robust to saturation and to commands not sent: ``f`` is what each thruster was really
commanded (from the currents sent, clipped), not what the law asked. A velocity step the
vehicle cannot make (beyond the physical acceleration bound of ``rovd.estimation.motion`` over
the window, e.g. a filter restart) or an invalid state starts the window again, with no verdict
meanwhile. Pure: no clock, no I/O; the daemon feeds it every tick.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from rovd import DOFS

_PARALLEL = 0.999  # |cos| between two columns above which no motion tells the thrusters apart


@dataclass(frozen=True, slots=True)
class ThrustCheckParams:
    """window_s [s]: the integration window W; model_error: ρ, relative error of the thrust and
    drag impulses; velocity_lag_s [s]: L, how far the velocity estimate may lag the vehicle;
    sigma_factor: the estimator's velocity σ is taken this many times (its filter's model is
    optimistic: the error against the bench's truth is 1.1-1.3 times it on Table VI);
    llr_alarm: the log-likelihood ratio Λ that calls a thruster reversed; hold_s [s]: how long the
    verdict must stand before it is reported; warmup_s [s]: no verdict until the state has
    been valid this long (the velocity filters converge after a start or a gap); dof_share: a
    DOF is served by a thruster when its column's entry is at least this fraction of the
    column's largest (normalized by the DOF's mass, so that metres and radians compare)."""

    window_s: float = 1.0
    model_error: float = 0.2
    velocity_lag_s: float = 0.15
    sigma_factor: float = 1.3
    llr_alarm: float = 12.5
    hold_s: float = 0.1
    warmup_s: float = 5.0
    dof_share: float = 0.05


@dataclass(frozen=True, slots=True)
class Doubt:
    """A thruster whose measured effect disagrees in sign with its thrust.

    thrusters: its name (several when their columns are parallel); gain: ĝ, the fraction of
    its commanded thrust the motion shows (−1: fully reversed); z: the standardized shift;
    dofs: the DOFs its column serves; since: when the verdict first stood [s]."""

    thrusters: tuple[str, ...]
    index: int
    gain: float
    z: float
    dofs: tuple[str, ...]
    since: float

    @property
    def reason(self) -> str:
        who = " or ".join(self.thrusters)
        return (
            f"thruster {who} pushes the wrong way (motion shows {self.gain:+.2f} of its "
            f"thrust, z = {self.z:.1f})"
        )


@dataclass(slots=True)
class Sample:
    """The integrals of eq. (3) at time t, from which any window's impulses follow."""

    t: float
    mv: list[float]  # m_k v_k [N s]
    drag: list[float]  # ∫ (d_q v|v| + d_l v + b) since the integration began [N s]
    force: list[float]  # ∫ f_j since the integration began [N s]
    sigma: list[float]  # m_k σ_v,k [N s]
    tau: list[float]  # B f commanded from t on [N | N m]


@dataclass(frozen=True, slots=True)
class Window:
    """One window's impulses: y (4,) what eq. (3) says the vehicle received; df (n,) ∫ f_j;
    u (4,) = B df, what the thrusters were asked for; s2 (4,) the variance of y − u; dmv (4,)
    the momentum change m Δv alone."""

    y: list[float]
    df: list[float]
    u: list[float]
    s2: list[float]
    dmv: list[float]


class Impulses:
    """Integrates eq. (3)'s terms tick by tick (pure): the drag of the body velocities and the
    thrust each thruster was commanded, held from one tick to the next."""

    def __init__(
        self,
        b: list[list[float]],
        model: Sequence[Sequence[float]],
        model_error: float,
        velocity_lag_s: float = 0.0,
    ):
        self.b = b
        self.lag2 = float(velocity_lag_s) ** 2
        self.n = len(b[0])
        self.m = [float(p[0]) for p in model]
        self.d_q = [float(p[1]) for p in model]
        self.d_l = [float(p[2]) for p in model]
        self.b_off = [float(p[3]) for p in model]
        self.rho2 = float(model_error) ** 2
        self._drag = [0.0] * 4
        self._force = [0.0] * self.n
        self._last: tuple[float, list[float], list[float]] | None = None  # t, v, f

    def restart(self) -> None:
        """Forget the previous tick: the next one starts a new integration."""
        self._last = None

    def step(
        self, t: float, v: list[float], f: list[float], sigma_v: Sequence[float]
    ) -> Sample | None:
        """The integrals at ``t`` with body velocities ``v`` [m/s | rad/s] and forces ``f``
        [N] commanded from ``t`` on; None (and a restart) when time does not advance."""
        last = self._last
        if last is not None:
            t0, v0, f0 = last
            h = t - t0
            if not h > 0:
                self._last = None
                return None
            for k in range(4):  # the drag terms of eq. (3), trapezoidal in v
                self._drag[k] += 0.5 * h * (self._dragterm(k, v0[k]) + self._dragterm(k, v[k]))
            for j in range(self.n):  # the force held from t0 to t (one setpoint per tick)
                self._force[j] += h * f0[j]
        self._last = (t, v, f)
        return Sample(
            t,
            [self.m[k] * v[k] for k in range(4)],
            list(self._drag),
            list(self._force),
            [self.m[k] * float(sigma_v[k]) for k in range(4)],
            [sum(self.b[k][j] * f[j] for j in range(self.n)) for k in range(4)],
        )

    def _dragterm(self, k: int, vk: float) -> float:
        return self.d_q[k] * vk * abs(vk) + self.d_l[k] * vk + self.b_off[k]

    def window(self, old: Sample, new: Sample) -> Window:
        """The impulses between two samples of one integration."""
        df = [a - b for a, b in zip(new.force, old.force, strict=True)]
        y, u, s2, dmv = [0.0] * 4, [0.0] * 4, [0.0] * 4, [0.0] * 4
        for k in range(4):
            dmv[k] = new.mv[k] - old.mv[k]
            dd = new.drag[k] - old.drag[k]
            y[k] = dmv[k] + dd
            uk = 0.0
            for bkj, dfj in zip(self.b[k], df, strict=True):  # plain floats: 4 x n, per tick
                uk += bkj * dfj
            u[k] = uk
            # The velocity estimate lags the vehicle by about L: the window's ends miss L times
            # the force there, so a force that changed over the window is uncertain by L |Δτ|.
            lag = self.lag2 * (new.tau[k] - old.tau[k]) ** 2
            s2[k] = (
                new.sigma[k] ** 2
                + old.sigma[k] ** 2
                + self.rho2 * (u[k] ** 2 + dd**2)
                + lag
                + 1e-12
            )
        return Window(y, df, u, s2, dmv)

    def fit(self, w: Window, j: int) -> tuple[float, float] | None:
        """(ĝ_j, z_j) of the one-fault model for thruster ``j`` (module docstring); None when
        it pushed too little in the window to say."""
        dfj = w.df[j]
        num = den = 0.0
        for k in range(4):
            c = self.b[k][j] * dfj
            if c != 0.0:
                q = c / w.s2[k]
                den += q * c
                num += q * (w.y[k] - w.u[k])
        if den < 1e-9:
            return None
        return 1.0 + num / den, num / math.sqrt(den)


class ThrustCheck:
    """The online sign check of every thruster (module docstring).

    Args:
        b: the 4 × n configuration matrix (rows x1..x4), ``rovd.control.allocation``'s.
        names: the thrusters' names, in ``b``'s column order.
        model: per DOF ``(m, d_q, d_l, b)`` of eq. (3) (the vehicle config's model).
        accel_max: per DOF the largest acceleration the vehicle can have [m/s² | rad/s²].
        params: thresholds (``ThrustCheckParams``).
    """

    def __init__(
        self,
        b: Sequence[Sequence[float]],
        names: Sequence[str],
        model: Sequence[Sequence[float]],
        accel_max: Sequence[float],
        params: ThrustCheckParams | None = None,
    ):
        self.b = [list(map(float, row)) for row in b]
        self.names = list(names)
        self.n = len(self.names)
        if len(self.b) != 4 or any(len(r) != self.n for r in self.b):
            raise ValueError(f"b must be 4 x {self.n}")
        self.m = [float(p[0]) for p in model]
        self.accel_max = [float(a) for a in accel_max]
        self.p = params or ThrustCheckParams()
        self.impulses = Impulses(self.b, model, self.p.model_error, self.p.velocity_lag_s)
        self._sigma_factor = self.p.sigma_factor
        self.groups = [parallel_group(self.b, self.names, j) for j in range(self.n)]
        self.serves = [self._dofs_of(j) for j in range(self.n)]
        self._win: deque[Sample] = deque()
        self._begin: float | None = None  # when the current integration began
        self._suspect: tuple[int, float] | None = None  # thruster, since
        self.doubt: Doubt | None = None  # latched until reset()
        self.gain = [1.0] * self.n  # ĝ_j of the last full window (1 without evidence)
        self.z = [0.0] * self.n
        self.llr = [0.0] * self.n  # Λ_j, reversed against healthy, of the last full window
        self.armed = False  # judging: the window is full and the warm-up over

    def _dofs_of(self, j: int) -> tuple[str, ...]:
        """The DOFs thruster j's column moves (per unit thrust, as acceleration b_kj / m_k)."""
        acc = [abs(self.b[k][j]) / self.m[k] for k in range(4)]
        top = max(acc)
        return tuple(DOFS[k] for k in range(4) if top > 0 and acc[k] >= self.p.dof_share * top)

    def reset(self) -> None:
        """Forget the window and any verdict (after the operator's reset)."""
        self._restart()
        self.doubt = None
        self.gain = [1.0] * self.n
        self.z = [0.0] * self.n
        self.llr = [0.0] * self.n

    def update(
        self,
        t: float,
        v: Sequence[float],
        valid: Sequence[bool],
        forces: Sequence[float],
        sigma_v: Sequence[float],
    ) -> Doubt | None:
        """Take the state at ``t`` [s] (body velocities ``v``, their ``valid`` flags and the
        estimator's σ ``sigma_v``) and the ``forces`` [N] each thruster is commanded from ``t``
        on. Returns the verdict once it stands (and on every later call until ``reset``)."""
        v = [float(x) for x in v]
        f = [float(x) for x in forces]
        if not (all(valid) and all(map(math.isfinite, v)) and all(map(math.isfinite, f))):
            self._restart()
            return self.doubt
        sample = self.impulses.step(t, v, f, [self._sigma_factor * s for s in sigma_v])
        if sample is None:
            self._restart()
            return self.doubt
        if self._begin is None:
            self._begin = t
        win = self._win
        win.append(sample)
        while len(win) > 1 and win[1].t <= t - self.p.window_s:
            win.popleft()
        old = win[0]
        self.armed = t - old.t >= self.p.window_s - 1e-9 and t - self._begin >= self.p.warmup_s
        if not self.armed:
            return self.doubt  # the window is not full yet, or the filters still converge
        self._judge(old, sample, t)
        return self.doubt

    def restart(self) -> None:
        """Forget the window (the verdict stays): the state estimate restarted, its velocity
        is not continuous with what came before."""
        self._restart()

    def _restart(self) -> None:
        self.armed = False
        self._begin = None
        self._win.clear()
        self.impulses.restart()
        self._suspect = None

    def _judge(self, old: Sample, new: Sample, t: float) -> None:
        w = self.impulses.window(old, new)
        span = new.t - old.t
        for k in range(4):
            # A velocity change no thrust can make: the estimate jumped (a restart), not the
            # vehicle. Start again rather than judge the thrusters on it.
            bound = self.m[k] * self.accel_max[k] * span + 4.0 * (new.sigma[k] + old.sigma[k])
            if abs(w.dmv[k]) > bound:
                self._restart()
                return
        best, best_llr = -1, 0.0
        for j in range(self.n):
            fit = self.impulses.fit(w, j)
            self.gain[j], self.z[j] = (1.0, 0.0) if fit is None else fit
            # Λ_j = −2 √D (z + √D) with √D = z / (ĝ − 1): reversed against healthy.
            g, z = self.gain[j], self.z[j]
            self.llr[j] = 0.0 if g == 1.0 else -2.0 * (z / (g - 1.0)) * (z + z / (g - 1.0))
            if self.llr[j] > best_llr:
                best, best_llr = j, self.llr[j]
        if self.doubt is not None:
            return
        if best >= 0 and best_llr > self.p.llr_alarm:
            if self._suspect is None or self._suspect[0] != best:
                self._suspect = (best, t)
            j, since = self._suspect
            if t - since >= self.p.hold_s - 1e-9:
                self.doubt = Doubt(
                    self.groups[j], j, self.gain[j], self.z[j], self._dofs_union(j), since
                )
        else:
            self._suspect = None

    def _dofs_union(self, j: int) -> tuple[str, ...]:
        """The DOFs of thruster j and of every thruster it cannot be told apart from."""
        idx = [self.names.index(nm) for nm in self.groups[j]]
        return tuple(d for d in DOFS if any(d in self.serves[i] for i in idx))


def parallel_group(b: list[list[float]], names: Sequence[str], j: int) -> tuple[str, ...]:
    """The thrusters whose columns of ``b`` are parallel to thruster j's (j included): no
    motion of the vehicle tells them apart."""
    cj = [r[j] for r in b]
    nj = math.sqrt(sum(c * c for c in cj))
    out = []
    for k in range(len(names)):
        ck = [r[k] for r in b]
        nk = math.sqrt(sum(c * c for c in ck))
        dot = abs(sum(x * y for x, y in zip(cj, ck, strict=True)))
        if nj > 0 and nk > 0 and dot / (nj * nk) > _PARALLEL:
            out.append(names[k])
    return tuple(out)
