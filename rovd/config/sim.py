"""The offline simulation (``rovd sim``): which DOFs, how long, and the plant's own truth."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import Field

from rovd.config.base import Finite, Positive, StrictModel
from rovd.config.vehicle import DofModel, DofName


class InitialState(StrictModel):
    """Plant state at t = 0: position x [m | rad] (world), velocity v [m/s | rad/s] (body)."""

    x: Finite = 0.0
    v: Finite = 0.0


class SimConfig(StrictModel):
    """Defaults of ``rovd sim``; the shipped values reproduce the paper's §III-G case.

    ``plant`` sets the simulated vehicle's true parameters apart from the controllers' model
    (``vehicle.model``) to create model error; ``control`` overrides keys of ``control.dof`` for
    the simulation only (Table IV differs from Table VII in γ4); ``substeps`` is the number of RK4
    steps of the plant per control period (the controller is held, zero-order, in between).
    """

    dofs: list[DofName] = ["x1"]
    duration_s: Positive = 160.0
    substeps: Annotated[int, Field(ge=1, le=1000)] = 1
    plant: dict[DofName, DofModel] = {}
    control: dict[DofName, dict[str, Any]] = {}
    initial: dict[DofName, InitialState] = {}
    freeze_adaptation_on_saturation: bool = True
