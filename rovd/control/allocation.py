"""Thrust allocation: τ (x1–x4) → thruster forces → amplifier currents (paper §IV, §V-F).

The controllers of §III each command one DOF's force or moment; together they form the body
wrench ``τ = [τ1 τ2 τ3 τ4]`` (surge, sway, heave, yaw). With ``B`` the 4 × n configuration
matrix (column j = the wrench of 1 N from thruster j), allocation solves ``B f = τ`` with the
weighted minimum-norm solution

    f = W⁻¹ Bᵀ (B W⁻¹ Bᵀ)⁻¹ τ = B⁺_W τ,

then maps each force to a current with the static thrust model of §IV, ``i_c = f / k_t`` (with
``k_t`` forward or reverse by the sign of ``f``), clipped to the amplifier's current limit. A
thruster with a thrust curve (an ESC) gets the curve's inverse instead, ``u = F⁻¹(f, V)`` at
the supply voltage ``V`` (``rovd.control.thrust_curve``), its command in the curve's unit where
the others carry amperes.

Supply voltage (:meth:`Allocator.set_supply`): a curve thruster's limits are the curve's at the
measured voltage, ``f_max(V) = F_max (V / V_ref)^γ``, so the saturation below, its flags and the
freeze of adaptation they drive see the authority the battery leaves, not the table's.

Saturation (§V-F: the stability proofs assume the thrusters deliver what the law asks; when
they cannot, the loop must know). Each thruster can push ``f_min ≤ f ≤ f_max`` (asymmetric).

- ``scale``: the whole wrench is shrunk by one factor ``s ∈ [0, 1]``, the largest that keeps
  every thruster within its limits, so ``τ_delivered = s τ`` keeps the commanded direction.
- ``priority``: DOFs are served in a configured order. Because ``B B⁺_W = I``, column k of
  ``B⁺_W`` produces DOF k alone, so each DOF gets its own factor ``s_k`` (the largest that fits
  in the thrust left over by the DOFs before it) and ``τ_delivered,k = s_k τ_k`` exactly.

A DOF is flagged saturated when it receives less than commanded (``s_k < 1`` and ``τ_k ≠ 0``):
the controllers use the flags for anti-windup and to freeze adaptation (§V-F found the adaptive
controllers suffer most from saturation).

A non-finite τ (NaN, ±inf) never reaches a current: :meth:`Allocator.allocate` returns zero
forces and currents, ``valid=False`` and every DOF flagged saturated. Pure: no I/O, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rovd.config.thrusters import ThrustersConfig, configuration_matrix
from rovd.control.thrust_curve import ThrustCurve

Array = NDArray[np.float64]

DOF_INDEX = {"x1": 0, "x2": 1, "x3": 2, "x4": 3}


@dataclass(frozen=True)
class Allocation:
    """The result of one allocation.

    currents (n,) [A]: command to each amplifier, ``|i| ≤ current_limit`` (a curve thruster's
    in the curve's unit, an ESC's throttle); forces (n,) [N]:
    thrust each thruster is expected to deliver; tau_delivered (4,) [N | N m]: ``B · forces``;
    saturated (4,) bool: DOF got less than commanded; scale (4,): per-DOF factor
    ``τ_delivered / τ`` in [0, 1] (1 where τ_k = 0); valid: False when τ was not finite (then
    every other field is zero / all-saturated).
    """

    currents: Array
    forces: Array
    tau_delivered: Array
    saturated: NDArray[np.bool_]
    scale: Array
    valid: bool = True


def weighted_pinv(b: Array, weights: ArrayLike | None = None) -> Array:
    """``B⁺_W = W⁻¹ Bᵀ (B W⁻¹ Bᵀ)⁻¹``: the minimum of ``Σ w_j f_j²`` subject to ``B f = τ``.

    Raises:
        ValueError: ``B`` does not have full row rank (some DOF cannot be produced).
    """
    n = b.shape[1]
    w_inv = np.diag(1.0 / np.asarray(weights if weights is not None else np.ones(n), float))
    gram = b @ w_inv @ b.T
    if np.linalg.matrix_rank(gram) < b.shape[0]:
        raise ValueError("configuration matrix does not have full row rank")
    return w_inv @ b.T @ np.linalg.inv(gram)


def _max_step(base: Array, step: Array, f_min: Array, f_max: Array) -> float:
    """Largest ``a ∈ [0, 1]`` with ``f_min ≤ base + a·step ≤ f_max`` (``base`` already inside)."""
    a = 1.0
    # Steps below 1 µN cannot move a thruster to its limit; ignoring them avoids 1/0 overflow.
    up = step > 1e-6
    down = step < -1e-6
    if up.any():
        a = min(a, float(np.min((f_max[up] - base[up]) / step[up])))
    if down.any():
        a = min(a, float(np.min((f_min[down] - base[down]) / step[down])))
    return max(a, 0.0)


class Allocator:
    """Maps the four-DOF wrench τ to thruster forces and amplifier currents.

    Built once from :class:`ThrustersConfig`; :meth:`allocate` allocates nothing on the heap
    beyond a few small numpy arrays and may be called every control tick.
    """

    def __init__(self, cfg: ThrustersConfig):
        if not cfg.unit:
            raise ValueError("no thrusters configured ([[thrusters.unit]] is empty)")
        self.cfg = cfg
        self.names = [t.name for t in cfg.unit]
        self.node_ids = [t.node_id for t in cfg.unit]
        # Column-major, as the matrix has always been laid out: BLAS rounds a product of another
        # layout differently in the last bit, and the allocation's results are kept bit for bit.
        self.b = np.asfortranarray(configuration_matrix(cfg.unit), dtype=float)
        self.pinv = weighted_pinv(self.b, cfg.weights)
        self.f_max = np.array([t.f_max for t in cfg.unit])
        self.f_min = np.array([t.f_min for t in cfg.unit])
        self.k_t = np.array([t.k_t for t in cfg.unit])
        self.k_t_rev = np.array([t.k_t_reverse for t in cfg.unit], dtype=float)
        self.i_limit = np.array([t.current_limit for t in cfg.unit])
        self.mode = cfg.saturation
        self.order = [DOF_INDEX[d] for d in cfg.priority]
        n = len(cfg.unit)
        # The same numbers as plain floats, for allocate's per-tick path.
        self._pinv_cols = self.pinv.T.tolist()  # column k: the forces of 1 unit of DOF k
        self._b_rows = self.b.tolist()
        self._f_min_l, self._f_max_l = self.f_min.tolist(), self.f_max.tolist()
        self._k_t_l, self._k_t_rev_l = self.k_t.tolist(), self.k_t_rev.tolist()
        self._i_limit_l = self.i_limit.tolist()
        # Thrust curves (None: the linear k_t model) and their (V / V_ref)^γ at the supply.
        self.curves = [None if t.curve is None else ThrustCurve.of(t.curve) for t in cfg.unit]
        self._curved = [j for j, c in enumerate(self.curves) if c is not None]
        self._gain_l = [1.0] * n
        self.supply: float | None = None
        self._zero = Allocation(
            currents=np.zeros(n),
            forces=np.zeros(n),
            tau_delivered=np.zeros(4),
            saturated=np.ones(4, dtype=bool),
            scale=np.zeros(4),
            valid=False,
        )

    @property
    def n(self) -> int:
        """Number of thrusters."""
        return len(self.names)

    def set_supply(self, volts: float | None) -> None:
        """The supply voltage [V] the curve thrusters run on (None: each curve's table voltage):
        their limits and commands follow it from the next allocation. Nothing changes for a
        thruster without a curve.

        Raises:
            ValueError: ``volts`` is not positive and finite (nothing is changed).
        """
        if volts is not None and not (math.isfinite(volts) and volts > 0.0):
            raise ValueError(f"supply voltage must be positive and finite, got {volts!r}")
        if volts == self.supply:
            return
        self.supply = None if volts is None else float(volts)
        for j in self._curved:
            curve = self.curves[j]
            assert curve is not None
            g = self._gain_l[j] = curve.gain(self.supply)
            self._f_max_l[j] = self.f_max[j] = curve.f_max(None) * g
            self._f_min_l[j] = self.f_min[j] = curve.f_min(None) * g

    def currents_for(self, forces: ArrayLike) -> Array:
        """``i_c = f / k_t`` (§IV), forward or reverse ``k_t`` by sign, clipped to the limit [A];
        a curve thruster's command through its curve's inverse at the supply voltage."""
        f = np.asarray(forces, dtype=float)
        i = np.where(f >= 0.0, f / self.k_t, f / self.k_t_rev)
        for j in self._curved:
            i[j] = self.curves[j].command(float(f[j]), self.supply)  # type: ignore[union-attr]
        return np.clip(i, -self.i_limit, self.i_limit)

    def forces_for(self, currents: ArrayLike) -> Array:
        """The inverse thrust model ``f = k_t · i_c`` [N] (what the bench plant applies); a
        curve thruster's thrust from its curve at the supply voltage."""
        i = np.asarray(currents, dtype=float)
        f = np.where(i >= 0.0, i * self.k_t, i * self.k_t_rev)
        for j in self._curved:
            f[j] = self.curves[j].thrust(float(i[j]), self.supply)  # type: ignore[union-attr]
        return f

    def allocate(self, tau: ArrayLike) -> Allocation:
        """Allocate ``tau`` (4,) [N, N, N, N m] to the thrusters.

        Returns an :class:`Allocation`; a non-finite ``tau`` gives the all-zero, ``valid=False``
        allocation (never a non-finite current).

        Raises:
            ValueError: ``tau`` does not have shape (4,).
        """
        t = np.asarray(tau, dtype=float)
        if t.shape != (4,):
            raise ValueError(f"tau must have shape (4,), got {t.shape}")
        tl = t.tolist()
        if not all(math.isfinite(v) for v in tl):
            return self._zero
        # Plain floats: a 4 x n problem does not pay numpy's per-call overhead (~40 calls), and
        # this runs every tick of the loop. The same arithmetic as the matrix form in the
        # module docstring; the tests hold it to the matrix form to 1e-12.
        n, f_min, f_max = self.n, self._f_min_l, self._f_max_l
        if self.mode == "scale":
            f = (self.pinv @ t).tolist()  # one matrix-vector call beats 20 float products
            s = _max_step_l([0.0] * n, f, f_min, f_max)
            f = [s * fj for fj in f]
            scale = [s if tk != 0.0 else 1.0 for tk in tl]
        else:
            pinv = self._pinv_cols
            f = [0.0] * n
            scale = [1.0] * 4
            for k in self.order:
                tk = tl[k]
                if tk == 0.0:
                    continue
                step = [c * tk for c in pinv[k]]
                s = _max_step_l(f, step, f_min, f_max)
                f = [fj + s * sj for fj, sj in zip(f, step, strict=True)]
                scale[k] = s
        # Round-off can leave f a hair outside its box; the current clip below is the hard limit.
        cur = []
        curves = self.curves
        for j in range(n):
            fj = f[j]
            if fj < f_min[j]:
                fj = f[j] = f_min[j]
            elif fj > f_max[j]:
                fj = f[j] = f_max[j]
            curve = curves[j]
            if curve is None:
                i = fj / self._k_t_l[j] if fj >= 0.0 else fj / self._k_t_rev_l[j]
            else:
                i = curve.command_ref(fj / self._gain_l[j])
            lim = self._i_limit_l[j]
            cur.append(-lim if i < -lim else (lim if i > lim else i))
        forces = np.array(f)
        saturated = [sc < 1.0 - 1e-9 and tk != 0.0 for sc, tk in zip(scale, tl, strict=True)]
        return Allocation(
            currents=np.array(cur),
            forces=forces,
            tau_delivered=self.b @ forces,
            saturated=np.array(saturated),
            scale=np.array(scale),
        )


def _max_step_l(base: list[float], step: list[float], f_min: list[float], f_max: list[float]):
    """:func:`_max_step` in plain floats (the allocation's per-tick path)."""
    a = 1.0
    for b, st, lo, hi in zip(base, step, f_min, f_max, strict=True):
        # Steps below 1 µN cannot move a thruster to its limit; ignoring them avoids 1/0.
        if st > 1e-6:
            a = min(a, (hi - b) / st)
        elif st < -1e-6:
            a = min(a, (lo - b) / st)
    return max(a, 0.0)
