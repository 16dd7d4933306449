"""Offline work: the simulator of §III-G (``sim``), reading run logs (``logread``), reports with
the paper's norms (``report``) and figures (``plots``), the plant's identification
(``identify``, from ``segments`` by ``fitting``) and log conversion (``logconvert``).

The names below load on first use (:mod:`rovd.lazy`): importing the package costs nothing.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rovd.lazy import lazy_exports

if TYPE_CHECKING:
    from rovd.analysis.logread import RunInfo, read_run
    from rovd.analysis.report import norms
    from rovd.analysis.sim import RECORDED, SimResult, simulate

__all__ = ["RECORDED", "RunInfo", "SimResult", "norms", "read_run", "simulate"]

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "rovd.analysis.logread": ("RunInfo", "read_run"),
        "rovd.analysis.report": ("norms",),
        "rovd.analysis.sim": ("RECORDED", "SimResult", "simulate"),
    },
)
