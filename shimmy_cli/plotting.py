"""Figures. Every number drawn comes from a stage's DataFrame; nothing is typed in here."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

STABLE_COLOUR, UNSTABLE_COLOUR = "#ffffff", "#e8908a"


def chart_figure(chart, boundaries, params, title=""):
    """Stable/unstable regions over (V, l), the refined boundary points and the line l = a."""
    V = np.sort(chart["V"].unique())
    ls = np.sort(chart["l"].unique())
    grid = chart.pivot(index="l", columns="V", values="stable").loc[ls, V].to_numpy()
    fig, ax = plt.subplots(figsize=(7, 4.8))
    cmap = ListedColormap([STABLE_COLOUR, UNSTABLE_COLOUR])
    ax.pcolormesh(V, ls, (~grid).astype(float), cmap=cmap, shading="nearest", vmin=0, vmax=1)
    colours = {1: "#b2182b", -1: "#2166ac"}
    for _, curve in boundaries.groupby("curve_id"):
        colour = colours[1 if curve["crossing"].mean() >= 0 else -1]
        if len(curve) > 1:
            ax.plot(curve["V"], curve["l"], color=colour, lw=1.2)
        else:
            ax.plot(curve["V"], curve["l"], "o", color=colour, ms=2.5)
    ax.axhline(params.a, color="k", ls="--", lw=0.8)
    ax.set_xlabel("towing speed V [m/s]")
    ax.set_ylabel("caster length l [m]")
    ax.set_xlim(V[0], V[-1])
    ax.set_ylim(ls[0], ls[-1])
    ax.set_title(title)
    handles = [
        Patch(facecolor=STABLE_COLOUR, edgecolor="0.5", label="stable"),
        Patch(facecolor=UNSTABLE_COLOUR, edgecolor="0.5", label="unstable"),
        Line2D([], [], color="#b2182b", label="boundary: loses stability as V grows"),
        Line2D([], [], color="#2166ac", label="boundary: regains stability as V grows"),
        Line2D([], [], color="k", ls="--", lw=0.8, label=f"l = a = {params.a:g} m"),
    ]
    ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.9)
    fig.tight_layout()
    return fig
