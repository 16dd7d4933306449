"""Controller selection and gains per DOF (paper §III, Tables IV, VI, VII)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BeforeValidator, Field

from rovd.config.base import Finite, NonNegative, Positive, StrictModel
from rovd.config.vehicle import DofName

CONTROLLERS: tuple[str, ...] = ("PD", "EL", "NL", "AEL", "ANL", "EANL")

_ALIASES = {"εANL": "EANL", "ϵANL": "EANL", "EPSANL": "EANL", "E-ANL": "EANL"}


def _controller_name(value: object) -> object:
    if isinstance(value, str):
        v = value.strip()
        return _ALIASES.get(v, _ALIASES.get(v.upper(), v.upper()))
    return value


ControllerName = Annotated[
    Literal["PD", "EL", "NL", "AEL", "ANL", "EANL"], BeforeValidator(_controller_name)
]
"""One of the six controllers; ``εANL`` may be written ``EANL`` (case-insensitive)."""

Gamma = tuple[NonNegative, NonNegative, NonNegative, NonNegative]


class DegradedGains(StrictModel):
    """The gains a DOF flies while the estimator reports it degraded (``VehicleState.degraded``:
    valid, but fed by fewer sensors, e.g. x1, x2 on USBL fixes alone without bottom lock).

    kp, kd as in ``DofControl``; they must lie in the stability region of the loop the DOF is
    left with: fixes at ``fix_rate_hz`` [Hz] (1: a USBL's usual rate) of σ ``meas_sigma`` [m |
    rad] (none: the ``dvl_usbl`` suite's ``usbl_sigma_m`` for x1, x2, else the DOF's
    ``kalman.meas_sigma``), and in the DOF's normal region too (the lost sensor may return
    while they fly), the ramp from the normal gains to them included
    (``rovd.control.gain_region.require_inside``). The core ramps kp, kd to them over
    ``ramp_s`` [s] when the DOF degrades and back when it no longer is
    (``rovd.control.gain_schedule``)."""

    kp: Positive
    kd: Positive
    fix_rate_hz: Annotated[Positive, Field(le=1000)] = 1.0
    meas_sigma: Positive | None = None
    ramp_s: Annotated[NonNegative, Field(le=60.0)] = 2.0


class DofControl(StrictModel):
    """The controller of one DOF and its gains.

    kp [N/m | N m/rad], kd [N s/m | N m s/rad] of eq. (8); gamma = diag(Γ) of eqs. (23)/(29)/(32)
    for ``[m, d_q, d_l, b]`` (γ_i >= 0, eq. 33; a zero freezes that estimate); eps = ε of eq. (32)
    [1/s], used by εANL only; psi0 = initial adaptive estimates ``[m, d_q, d_l, b]`` in the units of
    the vehicle model; tau_limit = symmetric force/torque limit [N | N m], none by default;
    adapt_hold_s [s]: after a tick whose force saturated, adaptation stays frozen this long,
    while the error wound up by the missing force decays (none: 2 m/kd, the decay time
    constant of the PD error dynamics m de'' + kd de' + kp e = 0, with m from the model);
    freeze_on_saturation: hold the adaptation on a saturated tick and for adapt_hold_s after;
    bumpless_enable: an enable starts the reference from the DOF's state and approaches the
    trajectory within the move limits (false: the trajectory from the enable on, a step).
    Both safeguards are on by default; off only to measure what they do.
    gain_region: kp, kd, gamma, eps must lie in the DOF's stability region
    (``rovd.control.stability``: the model, the loop and estimator rates, the thrust limits)
    or ``ControlCore`` refuses the config when it is built ("enforce":
    ``rovd.control.gain_region.require_inside``, at ``rovd run``'s start and in every bench
    run; loading the file does not judge the loop); "warn" accepts them with a WARNING at start, for
    experiments that probe the region's edge on the bench (Table XI's gain sets C and D), never
    for a vehicle in the water. Commands (``rovctl gains``) are always held to the region.
    """

    controller: ControllerName = "PD"
    kp: Positive
    kd: Positive
    gamma: Gamma = (0.0, 0.0, 0.0, 0.0)
    eps: NonNegative = 0.0
    psi0: tuple[Finite, Finite, Finite, Finite] = (0.0, 0.0, 0.0, 0.0)
    tau_limit: Positive | None = None
    adapt_hold_s: NonNegative | None = None
    freeze_on_saturation: bool = True
    bumpless_enable: bool = True
    gain_region: Literal["enforce", "warn"] = "enforce"
    degraded: DegradedGains | None = None


class ControlConfig(StrictModel):
    """The control loop: rate [Hz] and one controller per DOF."""

    rate_hz: Annotated[Positive, Field(le=5000)] = 100.0
    dof: dict[DofName, DofControl]
