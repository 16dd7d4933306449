"""The experiments of the paper's §V, re-run on the bench (``rov-hil experiment NAME``).

The names below load on first use (:mod:`rovd.lazy`): importing the package costs nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.lazy import lazy_exports

if TYPE_CHECKING:
    from .case import Case
    from .runner import Outcome, run_case
    from .specs import cases

__all__ = ["Case", "Outcome", "cases", "run_case"]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rovd.hil.experiments.runner": ("Outcome", "run_case"),
        "rovd.hil.experiments.case": ("Case",),
        "rovd.hil.experiments.specs": ("cases",),
    },
)
