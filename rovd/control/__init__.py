"""Control (paper §II-§III): the per-DOF vehicle model, the six tracking laws, the references,
thrust allocation and ``ControlCore``, the decisions of one tick. Pure computation: no I/O, no
clocks; the daemon, the simulator and the bench run the same objects.

The names below load on first use (:mod:`rovd.lazy`): importing the package costs nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.lazy import lazy_exports

if TYPE_CHECKING:
    from rovd.control.allocation import Allocation, Allocator
    from rovd.control.controllers import LAW_NAMES, ControlOutput, Law, TrackingController
    from rovd.control.core import ControlCore, TickResult
    from rovd.control.factory import (
        controller_from_config,
        plant_from_models,
        reference_from_specs,
    )
    from rovd.control.laws import ARRAY, SCALAR, LawParams, LawStep, law_step
    from rovd.control.model import PARAM_NAMES, Lumped, PlantParams
    from rovd.control.references import Join, Limits, build_reference
    from rovd.control.supervisor import Mode
    from rovd.control.trajectory import Hold, Move, Ref, Reference, Sinusoid

__all__ = [
    "ARRAY",
    "LAW_NAMES",
    "PARAM_NAMES",
    "SCALAR",
    "Allocation",
    "Allocator",
    "ControlCore",
    "ControlOutput",
    "Hold",
    "Join",
    "Law",
    "LawParams",
    "LawStep",
    "Limits",
    "Lumped",
    "Mode",
    "Move",
    "PlantParams",
    "Ref",
    "Reference",
    "Sinusoid",
    "TickResult",
    "TrackingController",
    "build_reference",
    "controller_from_config",
    "law_step",
    "plant_from_models",
    "reference_from_specs",
]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rovd.control.allocation": ("Allocation", "Allocator"),
        "rovd.control.controllers": ("LAW_NAMES", "ControlOutput", "Law", "TrackingController"),
        "rovd.control.core": ("ControlCore", "TickResult"),
        "rovd.control.factory": (
            "controller_from_config",
            "plant_from_models",
            "reference_from_specs",
        ),
        "rovd.control.laws": ("ARRAY", "SCALAR", "LawParams", "LawStep", "law_step"),
        "rovd.control.model": ("PARAM_NAMES", "Lumped", "PlantParams"),
        "rovd.control.references": ("Join", "Limits", "build_reference"),
        "rovd.control.supervisor": ("Mode",),
        "rovd.control.trajectory": ("Hold", "Move", "Ref", "Reference", "Sinusoid"),
    },
)
