"""The six trajectory-tracking controllers of §III: the state around the one law of
``rovd.control.laws`` (arrays for a batch, floats for one vehicle).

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

The law itself is written once, in ``rovd.control.laws.law_step``; this module keeps the
estimates and the gains and gives the law its numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rovd.control.laws import ARRAY, SCALAR, LawParams, feedforward, law_step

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

    The estimates are ``psi`` (shape ``(..., 4)``); ``params()`` gives the law's parameters as
    ``law_step`` takes them, per DOF as floats (``lanes()``) for a loop of one vehicle.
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
        self.kp = np.broadcast_to(self.kp, shape).copy()
        self.kd = np.broadcast_to(self.kd, shape).copy()
        self.eps = np.broadcast_to(eps_arr, shape).copy()
        fixed = np.isin(self.law, (Law.EL, Law.NL))[..., None]
        adaptive = np.isin(self.law, (Law.AEL, Law.ANL, Law.EANL))[..., None]
        init = np.zeros((*shape, 4)) if psi0 is None else np.asarray(psi0, dtype=float)
        psi = np.where(fixed, model, 0.0) + np.where(adaptive, init, 0.0)
        self.psi = np.array(np.broadcast_to(psi, (*shape, 4)))
        self.bounded = psi_min is not None or psi_max is not None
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
        self._last: ControlOutput | None = None
        self._last_q: Any = None  # the last step's s|s|, a_d and v_d, for undo_adaptation
        self._last_inputs: tuple[Any, Any] = (None, None)
        self._refresh()

    @property
    def shape(self) -> tuple[int, ...]:
        return self.law.shape

    def params(self) -> LawParams[Array]:
        """The law's parameters as arrays shaped like the state (``law_step`` with ``ARRAY``);
        derived once per change of law or gains."""
        if self._params is None:
            a = self.adaptive[..., None]
            gamma = np.broadcast_to(self.gamma, self.psi.shape) * a
            lo = np.where(a, self.psi_min, -np.inf)  # a fixed law's Ψ is its model
            hi = np.where(a, self.psi_max, np.inf)
            self._params = LawParams(
                kp=self.kp.copy(),
                kd=self.kd.copy(),
                exact=self.exact.astype(float),
                eps=self.eps_eff.copy(),
                gamma=_columns(gamma),
                adaptive=self.adaptive.copy(),
                adapts=bool(self.adaptive.any()),
                lower=_columns(lo) if self.bounded else None,
                upper=_columns(hi) if self.bounded else None,
            )
        return self._params

    def lanes(self) -> tuple[LawParams[float], ...]:
        """One vehicle's parameters per DOF as Python floats (``law_step`` with ``SCALAR``)."""
        if self._lanes is None:
            if self.law.ndim != 1:
                raise ValueError("lanes() is for one vehicle (a controller of shape (n,))")
            p = self.params()
            cols = [
                (c.tolist() for c in group) if group is not None else None
                for group in (p.gamma, p.lower, p.upper)
            ]
            gamma, lower, upper = (None if c is None else list(zip(*c, strict=True)) for c in cols)
            self._lanes = tuple(
                LawParams(
                    kp=p.kp[i].item(),
                    kd=p.kd[i].item(),
                    exact=p.exact[i].item(),
                    eps=p.eps[i].item(),
                    gamma=gamma[i],  # type: ignore[index]
                    adaptive=bool(p.adaptive[i]),
                    adapts=bool(p.adaptive[i]),
                    lower=None if lower is None else lower[i],
                    upper=None if upper is None else upper[i],
                )
                for i in range(self.law.shape[0])
            )
        return self._lanes

    def step(
        self,
        dx: ArrayLike,
        v_d: ArrayLike,
        a_d: ArrayLike,
        v: ArrayLike,
        dt: float,
        freeze: ArrayLike | None = None,
    ) -> ControlOutput:
        """One control step of ``law_step`` for every DOF; the estimates are kept.

        All vectors are in one frame, that of the velocities (the daemon's: the body frame,
        ``rovd.frames``); a one-dimensional simulation uses its world axis.

        Args:
            dx: the position error Δx = x_d − x_p of eq. (9) (heading error wrapped).
            v_d, a_d: the reference velocity and acceleration.
            v: the measured velocity v_p (the drag regressor of EL and AEL, eq. 11).
            dt: seconds since the previous step (>= 0).
            freeze: where to hold the estimates this step (saturated actuator, stale input).
        """
        np.copyto(self._psi_prev, self.psi)
        if self.law.ndim == 1:
            return self._step_one(dx, v_d, a_d, v, dt, freeze)
        hold = False if freeze is None else np.asarray(freeze, dtype=bool)
        psi = _columns(self.psi)
        r = law_step(ARRAY, self.params(), dx, v_d, a_d, v, psi, dt, hold)
        if r.psi is not psi:
            self.psi = np.stack(r.psi, axis=-1)
        tau = np.asarray(r.tau, dtype=float)
        valid = np.asarray(r.valid, dtype=bool)
        self._last_q = r.q
        dx_arr = np.asarray(dx, dtype=float)
        self._last = ControlOutput(tau, r.tau_ff, r.tau_p, r.tau_d, dx_arr, r.dv, valid)
        self._last_inputs = (np.asarray(a_d, dtype=float), np.asarray(v_d, dtype=float))
        return self._last

    def _step_one(self, dx, v_d, a_d, v, dt, freeze) -> ControlOutput:
        """``step`` for one vehicle: ``law_step`` per DOF on Python floats, ~10x cheaper than
        numpy's per-call overhead on 4-element arrays; the estimates stay in ``psi``."""
        n = self.law.shape[0]
        dxs, vds, ads, vs = _vec(dx, n), _vec(v_d, n), _vec(a_d, n), _vec(v, n)
        frozen = [False] * n if freeze is None else [bool(b) for b in _vec(freeze, n)]
        rows = self.psi.tolist()
        steps = [
            law_step(SCALAR, par, e, vd, ad, vp, row, dt, f)  # type: ignore[arg-type]
            for par, e, vd, ad, vp, row, f in zip(
                self.lanes(), dxs, vds, ads, vs, rows, frozen, strict=True
            )
        ]
        if any(r.psi is not row for r, row in zip(steps, rows, strict=True)):
            self.psi[...] = [r.psi for r in steps]
        self._last_q = [r.q for r in steps]
        self._last_inputs = (ads, vds)
        self._last = ControlOutput(
            np.array([r.tau for r in steps]),
            np.array([r.tau_ff for r in steps]),
            np.array([r.tau_p for r in steps]),
            np.array([r.tau_d for r in steps]),
            np.array(dxs, dtype=float),
            np.array([r.dv for r in steps]),
            np.array([r.valid for r in steps]),
        )
        return self._last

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
        a_d, v_d = (np.asarray(a, dtype=float) for a in self._last_inputs)
        tau_ff = feedforward(_columns(self.psi), a_d, np.asarray(self._last_q, float), v_d)
        tau = np.where(last.valid, tau_ff + last.tau_p + last.tau_d, 0.0)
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
        if kp is not None:
            self.kp[index] = kp
        if kd is not None:
            self.kd[index] = kd
        if g is not None:
            self.gamma = np.array(np.broadcast_to(self.gamma, self.psi.shape))
            self.gamma[index] = g
        if eps is not None:
            self.eps[index] = eps
        self._refresh()

    def _refresh(self) -> None:
        """Recompute what follows from the law, the gains and the bounds."""
        self.exact = np.isin(self.law, (Law.EL, Law.AEL))
        self.adaptive = np.isin(self.law, (Law.AEL, Law.ANL, Law.EANL))
        self.eps_eff = np.where(self.law == Law.EANL, self.eps, 0.0)
        self._params: LawParams[Array] | None = None
        self._lanes: tuple[LawParams[float], ...] | None = None


def _columns(a: Array) -> tuple[Array, Array, Array, Array]:
    """The four parameters ``[m, d_q, d_l, b]`` of a ``(..., 4)`` array, as views."""
    return a[..., 0], a[..., 1], a[..., 2], a[..., 3]


def _vec(a: Any, n: int) -> list:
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
