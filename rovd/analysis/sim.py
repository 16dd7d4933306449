"""Closed-loop simulation of the controllers against the model plant (paper §III-G).

The controller runs at the loop rate and its force is held (zero-order hold) while the plant,
eq. (5) per DOF, is integrated with ``substeps`` RK4 steps per period. Everything is vectorized
over a leading batch of trials, so a gain or parameter sweep is one call; one vehicle runs the
same law (``rovd.control.laws``) on floats, bit for bit the batch's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rovd.control.controllers import TrackingController
from rovd.control.laws import SCALAR, law_step
from rovd.control.model import Lumped, PlantParams, rk4_step
from rovd.control.trajectory import Reference, Sinusoid

Array = NDArray[np.float64]

_BLOCK = 1024  # reference samples taken at once by the one-vehicle loop

RECORDED = ("x_d", "v_d", "a_d", "x_p", "v_p", "tau", "tau_ff", "tau_p", "tau_d")


@dataclass
class SimResult:
    """Outcome of one simulation; arrays are shaped ``(..., n_dof)`` like the controller.

    x_err, v_err are the paper's norms ``mean|x_d - x_p|`` and ``mean|v_d - v_p|`` over the
    control ticks; psi_final the controllers' final ``[m, d_q, d_l, b]`` (estimate or model).
    ``series`` (when recorded) maps each name of ``RECORDED`` and ``psi`` to ``(n_ticks, ...)``.
    """

    t: Array
    x_err: Array
    v_err: Array
    psi_final: Array
    saturated_fraction: Array
    series: dict[str, Array] = field(default_factory=dict)


def simulate(
    plant: PlantParams,
    controller: TrackingController,
    reference: Reference,
    *,
    duration: float,
    rate_hz: float,
    x0: ArrayLike = 0.0,
    v0: ArrayLike = 0.0,
    substeps: int = 1,
    tau_limit: ArrayLike | None = None,
    freeze_on_saturation: bool = True,
    record: bool = True,
    progress: Callable[[float], object] | None = None,
) -> SimResult:
    """Run the closed loop from ``(x0, v0)`` at t = 0 for ``duration`` seconds.

    Args:
        plant: the true vehicle (may differ from the controller's model).
        controller: its state (estimates) advances; pass a fresh one per run.
        reference: sampled at each control tick.
        tau_limit: symmetric per-DOF force limit [N | N m] of the actuators, none if ``None``;
            where it clips, adaptation is frozen on the next tick if ``freeze_on_saturation``.
        record: keep the time series (memory ``n_ticks * batch * n_dof``); norms are always kept.
        progress: told the simulated time [s] now and then (a progress line; it rate-limits).
    """
    if substeps < 1:
        raise ValueError("substeps must be >= 1")
    if controller.law.ndim == 1:  # one vehicle: plain floats, see _simulate_one
        return _simulate_one(
            plant,
            controller,
            reference,
            duration=duration,
            rate_hz=rate_hz,
            x0=x0,
            v0=v0,
            substeps=substeps,
            tau_limit=tau_limit,
            freeze_on_saturation=freeze_on_saturation,
            record=record,
        )
    dt = 1.0 / rate_hz
    n = round(duration * rate_hz)
    shape = controller.shape
    lp = plant.lumped()
    x = np.array(np.broadcast_to(np.asarray(x0, dtype=float), shape))
    v = np.array(np.broadcast_to(np.asarray(v0, dtype=float), shape))
    lim = None if tau_limit is None else np.asarray(tau_limit, dtype=float)
    sat = np.zeros(shape, dtype=bool)
    sat_count = np.zeros(shape)
    sum_dx = np.zeros(shape)
    sum_dv = np.zeros(shape)
    series = {k: np.empty((n, *shape)) for k in RECORDED} if record else {}
    if record:
        series["psi"] = np.empty((n, *shape, 4))
    h = dt / substeps
    for k in range(n):
        if progress is not None and k % 256 == 0:
            progress(k * dt)
        r = reference.sample(k * dt)
        out = controller.step(
            r.x - x, r.v, r.a, v, dt if k else 0.0, sat if freeze_on_saturation else None
        )
        tau = out.tau
        if lim is not None:
            sat = np.abs(tau) > lim
            sat_count += sat
            tau = np.clip(tau, -lim, lim)
        sum_dx += np.abs(out.dx)
        sum_dv += np.abs(out.dv)
        if record:
            for name, val in (
                ("x_d", r.x),
                ("v_d", r.v),
                ("a_d", r.a),
                ("x_p", x),
                ("v_p", v),
                ("tau", tau),
                ("tau_ff", out.tau_ff),
                ("tau_p", out.tau_p),
                ("tau_d", out.tau_d),
            ):
                series[name][k] = val
            series["psi"][k] = controller.psi
        for _ in range(substeps):
            x, v = rk4_step(lp, x, v, tau, h)
    return SimResult(
        t=np.arange(n) * dt,
        x_err=sum_dx / max(n, 1),
        v_err=sum_dv / max(n, 1),
        psi_final=controller.psi.copy(),
        saturated_fraction=sat_count / max(n, 1),
        series=series,
    )


def _simulate_one(
    plant: PlantParams,
    controller: TrackingController,
    reference: Reference,
    *,
    duration: float,
    rate_hz: float,
    x0: ArrayLike,
    v0: ArrayLike,
    substeps: int,
    tau_limit: ArrayLike | None,
    freeze_on_saturation: bool,
    record: bool,
) -> SimResult:
    """``simulate`` for one vehicle (controller shape ``(n,)``): the same loop on plain floats.

    The laws are ``rovd.control.laws.law_step`` on floats per DOF, with the controller's parameters
    (``TrackingController.lanes``) and estimates, the plant the same ``rk4_step`` per DOF on
    floats: numpy's per-call overhead on 4-element arrays would be most of the cost. The law's
    arithmetic is the vectorized loop's, operation for operation (tests/analysis/test_sim.py);
    the controller's estimates are written back at the end.
    """
    n_dof = controller.law.shape[0]
    dt = 1.0 / rate_hz
    n = round(duration * rate_hz)
    lp = plant.lumped()
    par = [
        np.broadcast_to(np.asarray(a, dtype=float), (n_dof,)).tolist()
        for a in (lp.alpha, lp.beta, lp.mu, lp.nu)
    ]
    dofs = [Lumped(*p) for p in zip(*par, strict=True)]
    x = np.broadcast_to(np.asarray(x0, dtype=float), (n_dof,)).tolist()
    v = np.broadcast_to(np.asarray(v0, dtype=float), (n_dof,)).tolist()
    lim = None
    if tau_limit is not None:
        lim = np.broadcast_to(np.asarray(tau_limit, dtype=float), (n_dof,)).tolist()
    lanes = controller.lanes()
    psi = controller.psi.tolist()
    sat = [False] * n_dof
    no_freeze = [False] * n_dof
    sat_count = [0] * n_dof
    sum_dx = [0.0] * n_dof
    sum_dv = [0.0] * n_dof
    series = {k: np.empty((n, n_dof)) for k in RECORDED} if record else {}
    if record:
        series["psi"] = np.empty((n, n_dof, 4))
    h = dt / substeps
    rng = range(n_dof)
    block: list = []
    for k in range(n):
        if isinstance(reference, Sinusoid) and reference._floats is None:
            # Sampled a block of ticks at a time: one numpy call for 1024 ticks, not one per
            # tick (the sinusoid broadcasts over time as over DOFs).
            j = k % _BLOCK
            if j == 0:
                ts = (np.arange(k, min(k + _BLOCK, n)) * dt)[:, None]
                r = reference.sample(ts)  # type: ignore[arg-type]
                block = [np.broadcast_to(a, (len(ts), n_dof)).tolist() for a in r]
            rx, rv, ra = block[0][j], block[1][j], block[2][j]
        else:
            r = reference.sample(k * dt)
            rx, rv, ra = _vals(r.x, n_dof), _vals(r.v, n_dof), _vals(r.a, n_dof)
        dx = [rx[i] - x[i] for i in rng]
        frozen = sat if freeze_on_saturation else no_freeze
        dt_k = dt if k else 0.0
        steps = [
            law_step(SCALAR, lanes[i], dx[i], rv[i], ra[i], v[i], psi[i], dt_k, frozen[i])
            for i in rng
        ]
        tau = [r.tau for r in steps]
        psi = [r.psi for r in steps]
        dv = [r.dv for r in steps]
        if lim is not None:
            sat = [abs(tau[i]) > lim[i] for i in rng]
            tau = [min(max(tau[i], -lim[i]), lim[i]) for i in rng]
            for i in rng:
                sat_count[i] += sat[i]
        for i in rng:
            sum_dx[i] += abs(dx[i])
            sum_dv[i] += abs(dv[i])
        if record:
            for name, val in (
                ("x_d", rx),
                ("v_d", rv),
                ("a_d", ra),
                ("x_p", x),
                ("v_p", v),
                ("tau", tau),
                ("tau_ff", [r.tau_ff for r in steps]),
                ("tau_p", [r.tau_p for r in steps]),
                ("tau_d", [r.tau_d for r in steps]),
            ):
                series[name][k] = val
            series["psi"][k] = psi
        for _ in range(substeps):
            for i in rng:
                x[i], v[i] = rk4_step(dofs[i], x[i], v[i], tau[i], h)
    controller.psi[...] = psi
    m = max(n, 1)
    return SimResult(
        t=np.arange(n) * dt,
        x_err=np.array(sum_dx) / m,
        v_err=np.array(sum_dv) / m,
        psi_final=controller.psi.copy(),
        saturated_fraction=np.array(sat_count, dtype=float) / m,
        series=series,
    )


def _vals(a: ArrayLike, n: int) -> list[float]:
    """A reference sample's values as ``n`` floats (a scalar is broadcast)."""
    if isinstance(a, np.ndarray) and a.shape == (n,):
        return a.tolist()
    return np.broadcast_to(np.asarray(a, dtype=float), (n,)).tolist()
