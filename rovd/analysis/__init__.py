"""Offline work: the simulator of §III-G (``sim``), run-log reports with the paper's norms
(``report``) and figures (``plots``).

The names below load on first use (:mod:`rovd.lazy`): importing the package costs nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.lazy import lazy_exports

if TYPE_CHECKING:
    from rovd.analysis.report import RunInfo, norms, read_run
    from rovd.analysis.sim import RECORDED, SimResult, simulate

__all__ = ["RECORDED", "RunInfo", "SimResult", "norms", "read_run", "simulate"]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rovd.analysis.report": ("RunInfo", "norms", "read_run"),
        "rovd.analysis.sim": ("RECORDED", "SimResult", "simulate"),
    },
)
