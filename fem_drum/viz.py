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
