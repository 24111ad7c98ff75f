"""Figures (matplotlib, Agg backend): radial profiles, axial frames and profiles."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def radial_figure(title: str, xlabel: str = "x", ylabel: str = "ψ"):
    fig, ax = plt.subplots(figsize=(6.4, 4.4), constrained_layout=True)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.axhline(0.0, color="0.8", lw=0.8, zorder=0)
    return fig, ax


def save(fig, path):
    fig.savefig(path, dpi=130)
    plt.close(fig)


def colors(n: int):
    return plt.cm.viridis(np.linspace(0.0, 0.85, n))


def frames_figure(grids, times, x, y):
    """Fig. 4 style: one strip per time, ψ > 0 (S-rich) black, y across, x up."""
    n = len(grids)
    L, R = y[-1] - y[0], x[-1]
    width = 10.0
    strip = min(1.0, max(0.35, width * (2 * R) / L))
    fig, axes = plt.subplots(n, 1, figsize=(width, 0.55 + n * (strip + 0.32)), squeeze=False)
    for ax, grid, t in zip(axes[:, 0], grids, times):
        ax.imshow(
            (grid > 0).astype(float),
            cmap="Greys",
            vmin=0,
            vmax=1,
            origin="lower",
            extent=[y[0], y[-1], x[0], x[-1]],
            interpolation="nearest",
            aspect="auto",
        )
        ax.set_yticks([x[0], 0, x[-1]])
        ax.set_ylabel("x", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_title(f"t = {t:g}", fontsize=8, loc="left", pad=2)
    axes[-1, 0].set_xlabel("y (axial)")
    fig.suptitle("ψ > 0 (S-rich) black", fontsize=9)
    fig.tight_layout(h_pad=0.3)
    return fig, axes


def axial_profiles_figure(y, profiles, positions, times):
    """Fig. 5 style: ψ(x, y) vs y at each x in positions, one curve per time."""
    fig, axes = plt.subplots(
        len(positions), 1, figsize=(8, 2.4 * len(positions)), sharex=True, constrained_layout=True
    )
    for ax, x0, label in zip(axes, positions, "abcdef"):
        for color, t in zip(colors(len(times)), times):
            ax.plot(y, profiles[(x0, t)], color=color, lw=1.1, label=f"t = {t:g}")
        ax.axhline(0, color="0.8", lw=0.8, zorder=0)
        ax.set_ylabel(f"ψ({x0:g}, y)")
        ax.set_title(f"({label}) x = {x0:g}", fontsize=9, loc="left")
        ax.set_ylim(-1, 1)
    axes[0].legend(fontsize=7, ncol=len(times), loc="upper right")
    axes[-1].set_xlabel("y")
    return fig
