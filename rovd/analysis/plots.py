"""Figures in the style of the paper's Figs. 1-10 (tracking, errors, estimates, bar chart)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: the daemon and CI have no display
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

UNITS = {"x1": ("m", "m/s"), "x2": ("m", "m/s"), "x3": ("m", "m/s"), "x4": ("rad", "rad/s")}
PSI_LABELS = ("m̂", "d̂_Q", "d̂_L", "b̂")


def tracking_figure(
    path: Path, title: str, dof: str, t: NDArray, series: Mapping[str, NDArray]
) -> None:
    """Figs. 1-6: x_p vs x_d and v_p vs v_d (top), Δx and Δv (bottom)."""
    ux, uv = UNITS[dof]
    fig, ax = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    ax[0, 0].plot(t, series["x_d"], "k--", lw=1, label="x_d")
    ax[0, 0].plot(t, series["x_p"], "b", lw=1, label="x_p")
    ax[0, 0].set_ylabel(f"position [{ux}]")
    ax[0, 0].legend(loc="upper right")
    ax[0, 1].plot(t, series["v_d"], "k--", lw=1, label="v_d")
    ax[0, 1].plot(t, series["v_p"], "b", lw=1, label="v_p")
    ax[0, 1].set_ylabel(f"velocity [{uv}]")
    ax[0, 1].legend(loc="upper right")
    ax[1, 0].plot(t, series["x_d"] - series["x_p"], "r", lw=1)
    ax[1, 0].set_ylabel(f"Δx [{ux}]")
    ax[1, 1].plot(t, series["v_d"] - series["v_p"], "r", lw=1)
    ax[1, 1].set_ylabel(f"Δv [{uv}]")
    for a in ax[1]:
        a.set_xlabel("time [s]")
    for a in ax.flat:
        a.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def estimates_figure(
    path: Path,
    title: str,
    dof: str,
    t: NDArray,
    series: Mapping[str, NDArray],
    truth: Sequence[float] | None = None,
) -> None:
    """Figs. 7-9: m̂, d̂_Q, d̂_L, b̂ over time, then Δv and Δx."""
    ux, uv = UNITS[dof]
    fig, ax = plt.subplots(6, 1, figsize=(8, 10), sharex=True)
    for i, label in enumerate(PSI_LABELS):
        ax[i].plot(t, series["psi"][:, i], "b", lw=1)
        if truth is not None:
            ax[i].axhline(truth[i], color="k", ls=":", lw=1)
        ax[i].set_ylabel(label)
    ax[4].plot(t, series["v_d"] - series["v_p"], "r", lw=1)
    ax[4].set_ylabel(f"Δv [{uv}]")
    ax[5].plot(t, series["x_d"] - series["x_p"], "r", lw=1)
    ax[5].set_ylabel(f"Δx [{ux}]")
    ax[5].set_xlabel("time [s]")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def bar_figure(
    path: Path, title: str, dof: str, names: Sequence[str], x_err: NDArray, v_err: NDArray
) -> None:
    """Fig. 10: bar chart of X_err (top) and V_err (bottom) per controller."""
    ux, uv = UNITS[dof]
    fig, ax = plt.subplots(2, 1, figsize=(7, 6))
    pos = np.arange(len(names))
    ax[0].bar(pos, x_err, color="tab:blue")
    ax[0].set_ylabel(f"X_err [{ux}]")
    ax[1].bar(pos, v_err, color="tab:orange")
    ax[1].set_ylabel(f"V_err [{uv}]")
    for a in ax:
        a.set_xticks(pos, names)
        a.grid(alpha=0.3, axis="y")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
