"""The vehicle's decoupled plant model, per DOF (paper eqs. 3-5, Tables II and III)."""

from __future__ import annotations

from typing import Literal

from pydantic import model_validator

from ._base import Finite, NonNegative, NonPositive, Positive, StrictModel

DofName = Literal["x1", "x2", "x3", "x4"]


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


class VehicleConfig(StrictModel):
    """The vehicle: a name and the plant model of every controlled DOF."""

    name: str = "vehicle"
    model: dict[DofName, DofModel]

    @model_validator(mode="after")
    def _all_dofs(self) -> VehicleConfig:
        missing = [d for d in ("x1", "x2", "x3", "x4") if d not in self.model]
        if missing:
            raise ValueError(f"model is missing DOF(s) {', '.join(missing)}")
        return self
