"""The vehicle's decoupled plant model, per DOF (paper eqs. 3-5, Tables II and III)."""

from __future__ import annotations

from typing import Literal

from pydantic import model_validator

from rovd.config.base import Finite, NonNegative, NonPositive, Positive, StrictModel

DofName = Literal["x1", "x2", "x3", "x4"]

Range = tuple[Finite, Finite]
"""A closed interval ``[low, high]`` with ``low <= high``."""


class DofModel(StrictModel):
    """One DOF of eq. (3): ``tau = m*dv/dt + d_q*v*|v| + d_l*v + b``.

    Give either the physical parameters of Table III (``m, d_q, d_l, b``) or the lumped ones of
    Table II (``alpha, beta, mu, nu``); the lumped form is converted to the physical one.
    Units for x1-x3 / x4: m [kg | kg m^2/rad], d_q [kg/m | kg m^2], d_l [kg/s | kg m^2/(rad s)],
    b [N | N m]; alpha [1/kg | rad/(kg m^2)], beta [1/m | rad], mu [1/s], nu [m/s^2 | rad/s^2].
    """

    m: Positive | None = None
    d_q: NonNegative | None = None
    d_l: NonNegative | None = None
    b: Finite | None = None
    alpha: Positive | None = None
    beta: NonPositive | None = None
    mu: NonPositive | None = None
    nu: Finite | None = None

    @model_validator(mode="after")
    def _one_complete_form(self) -> DofModel:
        phys = (self.m, self.d_q, self.d_l, self.b)
        lump = (self.alpha, self.beta, self.mu, self.nu)
        has_phys = any(v is not None for v in phys)
        has_lump = any(v is not None for v in lump)
        if has_phys and has_lump:
            raise ValueError(
                "give either m, d_q, d_l, b (physical) or alpha, beta, mu, nu, not both"
            )
        if has_lump:
            if any(v is None for v in lump):
                raise ValueError("the lumped form needs all of alpha, beta, mu, nu (Table II)")
            # Table II: alpha = 1/m, beta = -d_q/m, mu = -d_l/m, nu = -b/m.
            m = 1.0 / self.alpha
            values = {"m": m, "d_q": -self.beta * m, "d_l": -self.mu * m, "b": -self.nu * m}
            for k, v in values.items():
                object.__setattr__(self, k, v)
            for k in ("alpha", "beta", "mu", "nu"):
                object.__setattr__(self, k, None)
        elif any(v is None for v in phys):
            raise ValueError("give all of m, d_q, d_l, b (Table III) or all of alpha, beta, mu, nu")
        return self

    @property
    def psi(self) -> tuple[float, float, float, float]:
        """The parameter vector ``Psi = [m, d_q, d_l, b]`` of eq. (19)."""
        return (self.m, self.d_q, self.d_l, self.b)  # type: ignore[return-value]


class DofBounds(StrictModel):
    """Physical range of each adaptive estimate of one DOF, ``[low, high]`` in the units of
    ``DofModel``; the adaptation is projected onto it and saved estimates outside it are refused.

    Unset ranges are derived from the model (``RovdConfig.psi_bounds``): m in [0, 10 m]; d_q
    and d_l each in [0, 10 D1], D1 = d_q + d_l the model's drag at unit speed (so a model
    without linear drag still lets d_l adapt); b in [-F, F] with F the most the thrusters can
    push in this DOF. Zero is the paper's starting estimate; a negative mass or drag estimate
    feeds forward a force that pushes the error the wrong way, and a buoyancy beyond what the
    thrusters can hold is not a vehicle that can be controlled.
    """

    m: Range | None = None
    d_q: Range | None = None
    d_l: Range | None = None
    b: Range | None = None

    @model_validator(mode="after")
    def _ordered(self) -> DofBounds:
        for name in ("m", "d_q", "d_l", "b"):
            r = getattr(self, name)
            if r is not None and not r[0] <= r[1]:
                raise ValueError(f"{name}: low {r[0]} is above high {r[1]}")
        return self


class VehicleConfig(StrictModel):
    """The vehicle: a name, the plant model of every controlled DOF and the physical range of
    each adaptive estimate (``bounds``, derived from the model where unset)."""

    name: str = "vehicle"
    model: dict[DofName, DofModel]
    bounds: dict[DofName, DofBounds] = {}

    @model_validator(mode="after")
    def _all_dofs(self) -> VehicleConfig:
        missing = [d for d in ("x1", "x2", "x3", "x4") if d not in self.model]
        if missing:
            raise ValueError(f"model is missing DOF(s) {', '.join(missing)}")
        return self
