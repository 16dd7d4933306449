"""Figures in the style of the paper's Figs. 1-10 (tracking, errors, estimates, bar chart), fit
for a paper or a review: every figure as a 300 dpi PNG and a PDF beside it, serif text with
mathtext symbols, units on every axis, legends outside the axes (never over a curve).

``actual`` names what is compared with the reference: ``"plant"`` (the simulation's true state,
``x_p``) or ``"estimate"`` (a run log has only the daemon's estimate ``x̂``, never the truth).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import matplotlib

matplotlib.use("Agg")  # files only: the daemon and CI have no display
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

DPI = 300
STYLE: dict[str, Any] = {
    "font.family": "serif",
    "font.serif": ["DejaVu Serif"],  # ships with matplotlib: the same figure on every machine
    "mathtext.fontset": "dejavuserif",
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "lines.linewidth": 1.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "legend.frameon": False,
    "axes.formatter.useoffset": False,  # tick labels in the unit on the axis, no "1e-6+1e-2"
    "savefig.dpi": DPI,
    "pdf.fonttype": 42,  # TrueType in the PDF: text stays text for a journal's checks
}

UNITS = {"x1": ("m", "m/s"), "x2": ("m", "m/s"), "x3": ("m", "m/s"), "x4": ("rad", "rad/s")}
# Units of Ψ̂ = [m, d_Q, d_L, b] of eq. (5) m ẍ + d_Q ẋ|ẋ| + d_L ẋ + b = τ: translation, rotation.
PSI_UNITS = {
    "lin": ("kg", "kg/m", "kg/s", "N"),
    "rot": (r"kg m$^2$", r"kg m$^2$", r"kg m$^2$/s", "N m"),
}
PSI_SYMBOLS = (r"$\hat{m}$", r"$\hat{d}_Q$", r"$\hat{d}_L$", r"$\hat{b}$")
FORCE_UNIT = {"x1": "N", "x2": "N", "x3": "N", "x4": "N m"}
TIME_LABEL = "time [s]"

Actual = Literal["plant", "estimate"]


def psi_labels(dof: str) -> list[str]:
    """Axis labels of m̂, d̂_Q, d̂_L, b̂ for ``dof``, with units."""
    units = PSI_UNITS["rot" if dof == "x4" else "lin"]
    return [f"{s} [{u}]" for s, u in zip(PSI_SYMBOLS, units, strict=True)]


def _actual(actual: Actual) -> tuple[str, str, str]:
    """(legend, position symbol, velocity symbol) of what is compared with the reference."""
    if actual == "plant":
        return "plant", r"$x_p$", r"$v_p$"
    return "estimate", r"$\hat{x}$", r"$\hat{v}$"


def figure(nrows: int, ncols: int, size: tuple[float, float], **kw: Any) -> tuple[Any, Any]:
    """A figure in :data:`STYLE` with a constrained layout (room for outside legends)."""
    with plt.rc_context(STYLE):
        return plt.subplots(nrows, ncols, figsize=size, layout="constrained", **kw)


def readable_limits(ax: Any, rel: float = 1e-9) -> None:
    """Widen a y axis whose span is only rounding noise (a held value that wobbles in its last
    bits: ticks would read 0.002000000000002) to ±5 % around it, as for a constant."""
    lo, hi = ax.get_ylim()
    mid, scale = (lo + hi) / 2, max(abs(lo), abs(hi))
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi - lo > rel * scale:
        return
    half = 0.05 * abs(mid) if mid != 0 else 0.05
    ax.set_ylim(mid - half, mid + half)


def save(fig: Any, path: Path) -> list[Path]:
    """``path`` (PNG, 300 dpi) and the same figure as PDF beside it; closes the figure."""
    path = Path(path)
    for ax in fig.axes:
        readable_limits(ax)
    written = []
    with plt.rc_context(STYLE):
        for p in (path.with_suffix(".png"), path.with_suffix(".pdf")):
            fig.savefig(p, dpi=DPI)
            written.append(p)
    plt.close(fig)
    return written


def legend_below(
    fig: Any, handles: Sequence[Any], labels: Sequence[str], ncol: int | None = None
) -> None:
    """One legend for the figure, below the axes (clear of every curve and of the title), in
    rows of ``ncol`` (default: all in one row up to four)."""
    with plt.rc_context(STYLE):
        n = ncol or (len(labels) if len(labels) <= 4 else 3)
        fig.legend(handles, labels, loc="outside lower center", ncol=max(1, n))


def _styled(draw: Callable[[], None]) -> None:
    with plt.rc_context(STYLE):
        draw()


def tracking_figure(
    path: Path,
    title: str,
    dof: str,
    t: NDArray,
    series: Mapping[str, NDArray],
    actual: Actual = "plant",
    xlabel: str = TIME_LABEL,
) -> list[Path]:
    """Figs. 1-6: actual vs desired position and velocity (top), Δx and Δv (bottom).

    ``series``: ``x_d``, ``v_d`` and ``x_p``, ``v_p`` (the plant's state or the estimate, as
    ``actual`` says); Δ is desired minus actual. NaN samples (a DOF not enabled) leave gaps.
    """
    ux, uv = UNITS[dof]
    name, xs, vs = _actual(actual)
    fig, ax = figure(2, 2, (7.0, 4.6), sharex=True)

    def draw() -> None:
        hd = ax[0, 0].plot(t, series["x_d"], "k--")[0]
        ha = ax[0, 0].plot(t, series["x_p"], "tab:blue")[0]
        ax[0, 0].set_ylabel(f"position [{ux}]")
        ax[0, 1].plot(t, series["v_d"], "k--")
        ax[0, 1].plot(t, series["v_p"], "tab:blue")
        ax[0, 1].set_ylabel(f"velocity [{uv}]")
        ax[1, 0].plot(t, series["x_d"] - series["x_p"], "tab:red")
        ax[1, 0].set_ylabel(rf"$\Delta x = x_d - ${xs} [{ux}]")
        ax[1, 1].plot(t, series["v_d"] - series["v_p"], "tab:red")
        ax[1, 1].set_ylabel(rf"$\Delta v = v_d - ${vs} [{uv}]")
        for a in ax[1]:
            a.set_xlabel(xlabel)
        fig.suptitle(title)
        legend_below(fig, [hd, ha], [r"desired ($x_d$, $v_d$)", f"{name} ({xs}, {vs})"])

    _styled(draw)
    return save(fig, path)


def estimates_figure(
    path: Path,
    title: str,
    dof: str,
    t: NDArray,
    series: Mapping[str, NDArray],
    truth: Sequence[float] | None = None,
    actual: Actual = "plant",
    xlabel: str = TIME_LABEL,
) -> list[Path]:
    """Figs. 7-9: the adaptive estimates m̂, d̂_Q, d̂_L, b̂ over time, then Δv and Δx;
    ``truth``: the plant's parameters, drawn dotted (a simulation knows them)."""
    ux, uv = UNITS[dof]
    _, xs, vs = _actual(actual)
    fig, ax = figure(6, 1, (6.0, 8.0), sharex=True)

    def draw() -> None:
        handles, labels = [], []
        for i, label in enumerate(psi_labels(dof)):
            h = ax[i].plot(t, series["psi"][:, i], "tab:blue")[0]
            if i == 0:
                handles.append(h)
                labels.append(r"controller's $\hat{\Psi}$")
            if truth is not None:
                ht = ax[i].axhline(truth[i], color="k", ls=":")
                if i == 0:
                    handles.append(ht)
                    labels.append("plant value")
            ax[i].set_ylabel(label)
        ax[4].plot(t, series["v_d"] - series["v_p"], "tab:red")
        ax[4].set_ylabel(rf"$\Delta v = v_d - ${vs} [{uv}]")
        ax[5].plot(t, series["x_d"] - series["x_p"], "tab:red")
        ax[5].set_ylabel(rf"$\Delta x = x_d - ${xs} [{ux}]")
        ax[5].set_xlabel(xlabel)
        fig.align_ylabels(ax)
        fig.suptitle(title)
        if truth is not None:  # one curve per axis needs no legend
            legend_below(fig, handles, labels)

    _styled(draw)
    return save(fig, path)


def bar_figure(
    path: Path, title: str, dof: str, names: Sequence[str], x_err: NDArray, v_err: NDArray
) -> list[Path]:
    """Fig. 10: bar chart of X_err (top) and V_err (bottom) per controller."""
    ux, uv = UNITS[dof]
    fig, ax = figure(2, 1, (5.0, 4.6))

    def draw() -> None:
        pos = np.arange(len(names))
        ax[0].bar(pos, x_err, color="tab:blue")
        ax[0].set_ylabel(rf"$X_{{err}}$ [{ux}]")
        ax[1].bar(pos, v_err, color="tab:orange")
        ax[1].set_ylabel(rf"$V_{{err}}$ [{uv}]")
        for a in ax:
            a.set_xticks(pos, names)
            a.grid(False, axis="x")
        ax[1].set_xlabel("controller")
        fig.suptitle(title)

    _styled(draw)
    return save(fig, path)
