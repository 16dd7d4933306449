"""Build the pure objects (plant, controllers, references) from validated configuration."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rovd.config import DofControl, DofModel, TrajectorySpec
from rovd.control.controllers import Law, TrackingController
from rovd.control.model import PlantParams
from rovd.control.references import Join, Limits, build_reference, stack
from rovd.control.trajectory import Reference


def plant_from_models(models: Sequence[DofModel]) -> PlantParams:
    """Physical parameters ``(n_dof,)`` from one validated ``DofModel`` per DOF."""
    return PlantParams.from_rows([m.psi for m in models])


def controller_from_config(
    controls: Sequence[DofControl],
    models: Sequence[DofModel],
    laws: Sequence[Law] | None = None,
    bounds: Sequence[tuple[Sequence[float], Sequence[float]]] | None = None,
) -> TrackingController:
    """A controller over ``len(laws)`` trials x ``len(controls)`` DOFs.

    Without ``laws`` it is one vehicle (shape ``(n_dof,)``) with each DOF's configured law; with
    ``laws`` every trial runs one law on all DOFs (shape ``(n_laws, n_dof)``), which is how
    ``rovd sim --controller all`` compares the six laws in one vectorized run. ``bounds``: one
    ``(psi_min, psi_max)`` per DOF (``RovdConfig.psi_bounds``) onto which adaptation is
    projected; none leaves the estimates unbounded.
    """
    kp = np.array([c.kp for c in controls])
    kd = np.array([c.kd for c in controls])
    gamma = np.array([c.gamma for c in controls])
    eps = np.array([c.eps for c in controls])
    psi0 = np.array([c.psi0 for c in controls])
    model = np.array([m.psi for m in models])
    if laws is None:
        law = np.array([Law.parse(c.controller) for c in controls])
    else:
        law = np.array([[int(lw)] * len(controls) for lw in laws])
    lo = hi = None
    if bounds is not None:
        lo = np.array([b[0] for b in bounds], dtype=float)
        hi = np.array([b[1] for b in bounds], dtype=float)
    return TrackingController(law, kp, kd, gamma, eps, model, psi0, lo, hi)


# A direct reference approaches nothing: only a move spec's own limits are used.
_NO_LIMITS = Limits(math.inf, math.inf)


def reference_from_specs(
    specs: Sequence[TrajectorySpec], x0: Sequence[float], t0: float = 0.0
) -> Reference:
    """A reference for ``len(specs)`` DOFs starting at ``t0`` from positions ``x0``: each DOF's
    trajectory itself (``Join.DIRECT`` of ``rovd.control.references``), the vehicle assumed
    at rest on it; all-sinusoid sets sample as one vectorized ``Sinusoid``.
    """
    refs = [
        build_reference(spec, float(x), 0.0, 0.0, _NO_LIMITS, t0, join=Join.DIRECT)
        for spec, x in zip(specs, x0, strict=True)
    ]
    return stack(refs)
