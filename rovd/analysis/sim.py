"""Closed-loop simulation of the controllers against the model plant (paper §III-G).

The controller runs at the loop rate and its force is held (zero-order hold) while the plant,
eq. (5) per DOF, is integrated with ``substeps`` RK4 steps per period. Everything is vectorized
over a leading batch of trials, so a gain or parameter sweep is one call.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rovd.control.controllers import TrackingController
from rovd.control.model import PlantParams, rk4_step
from rovd.control.trajectory import Reference

Array = NDArray[np.float64]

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
