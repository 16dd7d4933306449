"""The six trajectory-tracking controllers of §III, one vectorized implementation.

All six share one structure per DOF i (the PD and fixed laws are special cases):

    tau = Psi^T X(t) + kp*dx + kd*dv,          X = [a_d, s|s|, v_d, 1],  Psi = [m, d_q, d_l, b]
    dPsi/dt = Gamma X (dv + eps_eff*dx)          (adaptive laws only)

with ``dx = x_d - x_p`` and ``dv = v_d - v_p`` (eq. 9) and

======  =====================  ========================  ==========================
law     Psi                    s (drag regressor)        adaptation
======  =====================  ========================  ==========================
PD      0                      --                        --                    (8)
EL      model (Table III)      v_p                       --                    (11)
NL      model                  v_d                       --                    (13)
AEL     estimate               v_p                       eps_eff = 0      (18)+(23)
ANL     estimate               v_d                       eps_eff = 0      (25)+(29)
εANL    estimate               v_d                       eps_eff = eps    (25)+(32)
======  =====================  ========================  ==========================

Projection (Ioannou & Sun, §8.5.4): each estimate is kept in a configured physical range
``psi_min <= Psi <= psi_max``. With Γ diagonal, the Γ-weighted projection onto a box is a clip
per parameter, so the clipped law keeps the Lyapunov derivative of eq. (24)/(30) no larger than
the unclipped one, and a wound-up error can no longer carry an estimate to a nonsense value.

Arrays broadcast over leading axes: ``(4,)`` for one vehicle, ``(N, 4)`` for a batch of trials.
The controller holds its own state (the estimates Psi-hat); time enters only as the ``dt`` of
each step, measured by the caller.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


class Law(IntEnum):
    """Controller laws of §III; the value is the code stored per DOF."""

    PD = 0
    EL = 1
    NL = 2
    AEL = 3
    ANL = 4
    EANL = 5

    @classmethod
    def parse(cls, name: str) -> Law:
        key = name.strip().upper().replace("Ε", "E").replace("ϵ", "E")
        if key in ("ΕANL", "EPSANL"):
            key = "EANL"
        try:
            return cls[key]
        except KeyError:
            raise ValueError(f"unknown controller {name!r}; expected one of {LAW_NAMES}") from None

    @property
    def label(self) -> str:
        return "εANL" if self is Law.EANL else self.name


LAW_NAMES: tuple[str, ...] = tuple(law.name for law in Law)


@dataclass(frozen=True)
class ControlOutput:
    """One step's result; every term of tau is kept for telemetry (arrays shaped like the state).

    tau = tau_ff + tau_p + tau_d, with tau_ff = Psi^T X the model feedforward (zero for PD),
    tau_p = kp*dx, tau_d = kd*dv. ``valid`` is False where an input was not finite; there tau is
    zero and the estimates were left untouched.
    """

    tau: Array
    tau_ff: Array
    tau_p: Array
    tau_d: Array
    dx: Array
    dv: Array
    valid: NDArray[np.bool_]


class TrackingController:
    """PD, EL, NL, AEL, ANL and εANL (eqs. 8, 11, 13, 18+23, 25+29, 25+32), chosen per DOF.

    Args:
        law: a ``Law`` (or its int code) per DOF, shape broadcastable to the state.
        kp, kd: PD gains (> 0), per DOF.
        gamma: diag(Γ) per DOF, shape ``(..., 4)`` for ``[m, d_q, d_l, b]`` (γ_i >= 0, eq. 33).
        eps: ε of eq. (32) per DOF; only εANL uses it (ε = 0 gives exactly ANL).
        model_psi: ``[m, d_q, d_l, b]`` of the fixed laws EL and NL, shape ``(..., 4)``.
        psi0: initial estimates of the adaptive laws, shape ``(..., 4)``.
        psi_min, psi_max: range of the adaptive estimates, shape ``(..., 4)`` (none: unbounded);
            the adaptation is projected onto it.
    """

    def __init__(
        self,
        law: ArrayLike,
        kp: ArrayLike,
        kd: ArrayLike,
        gamma: ArrayLike,
        eps: ArrayLike,
        model_psi: ArrayLike,
        psi0: ArrayLike | None = None,
        psi_min: ArrayLike | None = None,
        psi_max: ArrayLike | None = None,
    ):
        law_arr = np.asarray(law, dtype=np.int64)
        if np.any((law_arr < 0) | (law_arr > max(Law))):
            raise ValueError("law codes must be Law values")
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)
        self.gamma = np.asarray(gamma, dtype=float)
        eps_arr = np.asarray(eps, dtype=float)
        model = np.asarray(model_psi, dtype=float)
        if np.any(self.kp <= 0) or np.any(self.kd <= 0):
            raise ValueError("kp and kd must be > 0 (eq. 8)")
        if np.any(self.gamma < 0) or np.any(eps_arr < 0):
            raise ValueError("gamma and eps must be >= 0 (eq. 33)")
        shape = np.broadcast_shapes(law_arr.shape, self.kp.shape, self.kd.shape, eps_arr.shape)
        self.law = np.broadcast_to(law_arr, shape).copy()
        self.exact = np.isin(self.law, (Law.EL, Law.AEL))
        self.adaptive = np.isin(self.law, (Law.AEL, Law.ANL, Law.EANL))
        self.eps_eff = np.where(self.law == Law.EANL, eps_arr, 0.0)
        self.eps = np.broadcast_to(eps_arr, shape).copy()
        fixed = np.isin(self.law, (Law.EL, Law.NL))[..., None]
        init = np.zeros((*shape, 4)) if psi0 is None else np.asarray(psi0, dtype=float)
        psi = np.where(fixed, model, 0.0) + np.where(self.adaptive[..., None], init, 0.0)
        self.psi = np.array(np.broadcast_to(psi, (*shape, 4)))
        self._bounded = psi_min is not None or psi_max is not None
        lo = np.broadcast_to(
            -np.inf if psi_min is None else np.asarray(psi_min, float), self.psi.shape
        )
        hi = np.broadcast_to(
            np.inf if psi_max is None else np.asarray(psi_max, float), self.psi.shape
        )
        if not np.all(lo <= hi):
            raise ValueError("psi_min must not exceed psi_max")
        self.psi_min, self.psi_max = np.array(lo), np.array(hi)
        self._psi_prev = self.psi.copy()
        self._gamma_eff = np.broadcast_to(self.gamma, self.psi.shape) * self.adaptive[..., None]
        self._any_adaptive = bool(self.adaptive.any())
        self._exact_f = self.exact.astype(float)
        self._set_projection()
        self._regressor = np.ones((*shape, 4))  # X of eqs. (21)/(27); last entry stays 1
        self._last: ControlOutput | None = None
        self._small: tuple | None = None  # the gains as plain floats, see _small_params

    @property
    def shape(self) -> tuple[int, ...]:
        return self.law.shape

    def step(
        self,
        dx: Array,
        v_d: Array,
        a_d: Array,
        v: Array,
        dt: float,
        freeze: NDArray[np.bool_] | None = None,
    ) -> ControlOutput:
        """One control step: τ of eq. (8) (PD), (11) (EL), (13) (NL), (18) (AEL) or (25) (ANL,
        εANL) at the measured velocity, the estimates first integrated over ``dt``.

        The estimates move by forward Euler of eq. (23)/(29)/(32) over ``dt`` (the actual time
        since the previous step) with this step's regressor and error, then τ is computed with
        them. Where ``freeze`` is True (saturated actuator, stale input) they are held.

        All vectors are in one frame, that of the velocities (the daemon's: the body frame,
        ``rovd.frames``); a one-dimensional simulation uses its world axis.

        Args:
            dx: the position error Δx = x_d − x_p of eq. (9) (heading error wrapped).
            v_d, a_d: the reference velocity and acceleration.
            v: the measured velocity v_p (the drag regressor of EL and AEL, eq. 11).
            dt: seconds since the previous step (>= 0).
            freeze: where to hold the estimates this step.
        """
        if self.law.ndim == 1:  # one vehicle: plain floats (see ``step_floats``)
            return self._step_small(dx, v_d, a_d, v, dt, freeze)
        dv = v_d - v
        s = v_d + self._exact_f * (v - v_d)
        X = self._regressor
        X[..., 0] = a_d
        np.multiply(s, np.abs(s), out=X[..., 1])
        X[..., 2] = v_d
        # A non-finite input makes this sum non-finite (inf - inf included).
        valid = np.isfinite(dx + dv + a_d)
        hold = ~valid if freeze is None else ~valid | freeze
        if dt > 0 and self._any_adaptive:
            np.copyto(self._psi_prev, self.psi)
            w = dt * (dv + self.eps_eff * dx)
            update = self._gamma_eff * X * w[..., None]
            if hold.any():
                update[hold] = 0.0
            self.psi += update
            if self._bounded:
                np.clip(self.psi, self._lo_eff, self._hi_eff, out=self.psi)
        else:
            np.copyto(self._psi_prev, self.psi)
        tau_ff = np.vecdot(self.psi, X)
        tau_p = self.kp * dx
        tau_d = self.kd * dv
        tau = tau_ff + tau_p + tau_d
        if not valid.all():
            tau[~valid] = 0.0
        self._last = ControlOutput(tau, tau_ff, tau_p, tau_d, dx, dv, valid)
        return self._last

    def _step_small(self, dx, v_d, a_d, v, dt, freeze) -> ControlOutput:
        """``step`` for one vehicle (shape ``(n,)``): the law of ``step_floats`` on plain
        floats, ~10x cheaper than numpy's per-call overhead on 4-element arrays; the estimates
        stay in ``psi`` (numpy) for everyone else. Agrees with the vectorized form to 1e-12
        (tests/control/test_controllers.py)."""
        n, kp, kd, exact, eps_eff, gamma_eff, bounds = self._small_params()
        adapt = dt > 0 and self._any_adaptive
        dxl = _vec(dx, n)
        r = step_floats(
            dxl,
            _vec(v_d, n),
            _vec(a_d, n),
            _vec(v, n),
            dt if adapt else 0.0,
            None if freeze is None else [bool(b) for b in _vec(freeze, n)],
            self.psi.tolist(),
            kp,
            kd,
            exact,
            eps_eff,
            gamma_eff if adapt else None,
            bounds if adapt else None,
            self._vecdot,
        )
        tau, tau_ff, tau_p, tau_d, dv, valid, _, _ = r  # Ψ̂ and X stored by _vecdot
        out = ControlOutput(
            np.array(tau),
            np.array(tau_ff),
            np.array(tau_p),
            np.array(tau_d),
            np.array(dxl, dtype=float),
            np.array(dv),
            np.array(valid),
        )
        self._last = out
        return out

    def _small_params(self) -> tuple:
        """The gains of one vehicle as plain floats for ``step_floats``, converted once per
        change (every setter clears them) instead of once per tick."""
        if self._small is None:
            n = self.law.shape[0]
            bounds = (self._lo_eff.tolist(), self._hi_eff.tolist()) if self._bounded else None
            self._small = (
                n,
                _vec(self.kp, n),
                _vec(self.kd, n),
                self._exact_f.tolist(),
                self.eps_eff.tolist(),
                self._gamma_eff.tolist(),
                bounds,
            )
        return self._small

    def _vecdot(self, psi: list[list[float]], X: list[list[float]]) -> list[float]:
        """Ψ̂ᵀX by numpy's dot, as the vectorized path takes it, so that one vehicle's τ is
        bit for bit the batch's (a plain sum rounds differently in the last bit); the
        estimates and the regressor are stored on the way."""
        np.copyto(self._psi_prev, self.psi)
        self.psi[...] = psi
        self._regressor[...] = X
        return np.vecdot(self.psi, self._regressor).tolist()

    def undo_adaptation(self, mask: NDArray[np.bool_]) -> ControlOutput:
        """Take back the last step's estimate update where ``mask`` (e.g. the allocation found
        that step's force saturated) and return that step's output with τ recomputed from the
        held estimates, so the freeze acts on the same tick as the saturation it answers.

        Raises:
            RuntimeError: no step taken yet.
        """
        last = self._last
        if last is None:
            raise RuntimeError("undo_adaptation before any step")
        m = np.asarray(mask, dtype=bool) & self.adaptive
        if not m.any():
            return last
        self.psi[m] = self._psi_prev[m]
        tau_ff = np.vecdot(self.psi, self._regressor)
        tau = tau_ff + last.tau_p + last.tau_d
        if not last.valid.all():
            tau[~last.valid] = 0.0
        self._last = ControlOutput(
            tau, tau_ff, last.tau_p, last.tau_d, last.dx, last.dv, last.valid
        )
        return self._last

    # ---- changes while running (one vehicle: ``index`` is a DOF) ------------------------

    def set_law(self, index: int, law: Law, model_psi: ArrayLike) -> None:
        """Select the law of one DOF.

        Ψ of a fixed law (EL, NL) becomes ``model_psi``; PD's is 0; an adaptive law keeps the Ψ
        in use as its starting estimate (so NL -> ANL, or ANL -> εANL, leaves τ continuous).
        """
        law = Law(law)
        self.law[index] = law
        if law in (Law.EL, Law.NL):
            self.psi[index] = np.asarray(model_psi, dtype=float)
        elif law is Law.PD:
            self.psi[index] = 0.0
        self._refresh()

    def set_gains(
        self,
        index: int,
        kp: float | None = None,
        kd: float | None = None,
        gamma: ArrayLike | None = None,
        eps: float | None = None,
    ) -> None:
        """Set gains of one DOF at once (the caller ramps kp, kd if τ must not jump).

        Raises:
            ValueError: kp or kd <= 0, or a γ_i or ε < 0 (eqs. 8, 33); nothing is changed.
        """
        if (kp is not None and not kp > 0) or (kd is not None and not kd > 0):
            raise ValueError("kp and kd must be > 0 (eq. 8)")
        g = None if gamma is None else np.asarray(gamma, dtype=float)
        if (g is not None and not np.all(g >= 0)) or (eps is not None and not eps >= 0):
            raise ValueError("gamma and eps must be >= 0 (eq. 33)")
        self._small = None
        if kp is not None:
            self.kp[index] = kp
        if kd is not None:
            self.kd[index] = kd
        if g is not None:
            self.gamma = np.array(np.broadcast_to(self.gamma, self.psi.shape))
            self.gamma[index] = g
        if eps is not None:
            self.eps[index] = eps
        if g is not None or eps is not None:  # kp, kd enter nothing derived
            self._refresh()

    def _refresh(self) -> None:
        """Recompute what __init__ derives from the law, Γ, ε and the bounds."""
        self._small = None
        self.exact = np.isin(self.law, (Law.EL, Law.AEL))
        self.adaptive = np.isin(self.law, (Law.AEL, Law.ANL, Law.EANL))
        self.eps_eff = np.where(self.law == Law.EANL, self.eps, 0.0)
        self._gamma_eff = np.broadcast_to(self.gamma, self.psi.shape) * self.adaptive[..., None]
        self._any_adaptive = bool(self.adaptive.any())
        self._exact_f = self.exact.astype(float)
        self._set_projection()

    def _set_projection(self) -> None:
        """Bounds as applied: only adaptive DOFs are projected (a fixed law's Ψ is its model)."""
        a = self.adaptive[..., None]
        self._lo_eff = np.where(a, self.psi_min, -np.inf)
        self._hi_eff = np.where(a, self.psi_max, np.inf)


def _vec(a, n: int) -> list:
    """``a`` as a list of ``n`` Python numbers (a scalar is broadcast, as numpy would)."""
    if isinstance(a, np.ndarray):
        if a.shape == (n,):
            return a.tolist()
        return np.broadcast_to(a, (n,)).tolist()
    if isinstance(a, int | float | np.generic):
        return [a] * n
    out = list(a)
    if len(out) != n:
        raise ValueError(f"expected {n} values, got {len(out)}")
    return out


def step_floats(
    dx: list[float],
    v_d: list[float],
    a_d: list[float],
    v: list[float],
    dt: float,
    freeze: list[bool] | None,
    psi: list[list[float]],
    kp: list[float],
    kd: list[float],
    exact: list[float],
    eps_eff: list[float],
    gamma_eff: list[list[float]] | None,
    bounds: tuple[list[list[float]], list[list[float]]] | None,
    dot: Callable[[list[list[float]], list[list[float]]], list[float]] | None = None,
):
    """One step of the laws of ``TrackingController.step`` for one vehicle, in plain floats.

    The same arithmetic, term by term: ``s = v_d + exact (v_p - v_d)`` (v_p for EL/AEL, v_d for
    the others, eqs. 11/13), ``X = [a_d, s|s|, v_d, 1]``; where ``dt > 0`` and ``gamma_eff`` is
    given, forward Euler of ``dΨ̂/dt = Γ X (dv + ε dx)`` (eqs. 23/29/32) except where held
    (``freeze`` or a non-finite input), then clipped to ``bounds``; ``τ = Ψ̂ᵀX + kp dx + kd dv``
    (zero where an input is not finite). ``psi`` is not changed: the estimates after the step
    are returned (the same list when nothing adapted). ``dot(psi, X)``: Ψ̂ᵀX per DOF, if not
    the plain sum.

    Returns:
        ``(tau, tau_ff, tau_p, tau_d, dv, valid, psi, X)`` as lists.
    """
    isfinite = math.isfinite
    dv = [vd - vp for vd, vp in zip(v_d, v, strict=True)]
    X = []
    valid = []
    for vd, vp, ad, ex, e, d in zip(v_d, v, a_d, exact, dx, dv, strict=True):
        s = vd + ex * (vp - vd)
        X.append([ad, s * abs(s), vd, 1.0])
        valid.append(isfinite(e + d + ad))
    if gamma_eff is not None and dt > 0:
        new = []
        for i, row in enumerate(psi):
            if valid[i] and not (freeze is not None and freeze[i]):
                w = dt * (dv[i] + eps_eff[i] * dx[i])
                g, x = gamma_eff[i], X[i]
                row = [
                    row[0] + g[0] * x[0] * w,
                    row[1] + g[1] * x[1] * w,
                    row[2] + g[2] * x[2] * w,
                    row[3] + g[3] * x[3] * w,
                ]
            if bounds is not None:  # every row, held ones too (as the vectorized clip does)
                lo, hi = bounds[0][i], bounds[1][i]
                row = [min(max(p, a), b) for p, a, b in zip(row, lo, hi, strict=True)]
            new.append(row)
        psi = new
    if dot is None:
        tau_ff = [
            p[0] * x[0] + p[1] * x[1] + p[2] * x[2] + p[3] * x[3]
            for p, x in zip(psi, X, strict=True)
        ]
    else:
        tau_ff = dot(psi, X)
    tau_p = [k * e for k, e in zip(kp, dx, strict=True)]
    tau_d = [k * d for k, d in zip(kd, dv, strict=True)]
    tau = [
        ff + tp + td if ok else 0.0
        for ff, tp, td, ok in zip(tau_ff, tau_p, tau_d, valid, strict=True)
    ]
    return tau, tau_ff, tau_p, tau_d, dv, valid, psi, X
