"""Stage `chart`: linear stability chart of the rectilinear motion over (V, l).

Semi-discretisation of the linearised DDE on a grid; boundaries refined by root-finding on
the semi-discretised growth rate along each grid l and polished on the exact D(iω) = 0. A
stability change that the grid's sign changes miss (a lobe between two grid speeds) is found
from the exact crossings at that l and solved the same way (`inserted`).
Writes chart.parquet, boundaries.parquet and chart.png (PDF, SVG with --formats).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..analysis.chart_exact import ExactRowTask, exact_row
from ..analysis.chart_grid import EXACT_NOT_ASKED, EXACT_STABLE, NEUTRAL_TOL, ColumnTask, RowTask, column, refine_row
from ..config import ChartSettings, chart_settings
from ..executor import Executor
from ..model.interface import has_state_space
from ..model.parameters import ModelParameters
from ..numerics.linking import link_nearest
from .base import Stage


def link_curves(b: pd.DataFrame, contact_half_length: float, max_phase_jump=1.0, max_rel_dv=0.25, l_step=np.inf) -> np.ndarray:
    """Curve ids joining boundary points of neighbouring grid l (at most l_step [m] apart: a
    curve ends at a level without a boundary), by nearest delay phase φ = 2aω/V (continuous
    along a curve) and speed. Returns an id per row of `b`."""
    if b.empty:
        return np.full(0, -1)
    phase = (2.0 * contact_half_length * b["omega"] / b["V"]).to_numpy()
    V, ls = b["V"].to_numpy(), b["l"].to_numpy()

    def cost(row, last):
        dv = abs(V[row] - V[last]) / V[last]
        if dv > max_rel_dv or ls[row] - ls[last] > 1.5 * l_step:
            return None
        return abs(phase[row] - phase[last]) / max_phase_jump + dv / max_rel_dv

    return link_nearest(b["l"].to_numpy(), cost)


def compute_chart(p: ModelParameters, settings: ChartSettings, executor: Executor | None = None):
    """(chart, boundaries) DataFrames for the grid of `settings`. Pure: no files."""
    executor = executor or Executor()
    V = np.linspace(settings.v_min, settings.v_max, settings.n_v)
    ls = np.linspace(settings.l_min, settings.l_max, settings.n_l)
    if not has_state_space(p):
        return _exact_chart(p, executor, V, ls)
    # Low speeds (long delays) cost most: start them first for load balance.
    order = np.argsort(V)
    cols = executor.map(column, [ColumnTask(p, V[j], ls, settings) for j in order], "chart grid")
    data = np.empty((settings.n_l, settings.n_v, 3))
    steps = np.empty((settings.n_l, settings.n_v), dtype=int)
    decided = np.empty((settings.n_l, settings.n_v, 3))
    for j, (vals, st, dec) in zip(order, cols, strict=True):
        data[:, j, :], steps[:, j], decided[:, j, :] = vals, st, dec
    exact = decided[..., 0]
    stable = np.where(exact == EXACT_NOT_ASKED, data[..., 1] < -NEUTRAL_TOL, exact == EXACT_STABLE)
    LL, VV = np.meshgrid(ls, V, indexing="ij")
    chart = pd.DataFrame(
        dict(
            V=VV.ravel(),
            l=LL.ravel(),
            spectral_radius=data[..., 0].ravel(),
            growth_rate=decided[..., 1].ravel(),
            frequency=decided[..., 2].ravel(),
            stable=stable.ravel(),
            exact=(exact != EXACT_NOT_ASKED).ravel(),
            steps_per_delay=steps.ravel(),
        )
    )
    tasks = [RowTask(p, ls[i], V, data[i, :, 1], steps[i], settings, data[i, :, 2]) for i in range(settings.n_l)]
    rows = [r for row in executor.map(refine_row, tasks, "boundaries") for r in row]
    return chart, _boundaries(p, rows, ls)


def _exact_chart(p, executor, V, ls):
    """The chart of a model without a state-space form, from its exact D (`chart_exact`): no
    spectral radius (nan), steps_per_delay 0, every point `exact`."""
    results = executor.map(exact_row, [ExactRowTask(p, l, V) for l in ls], "chart rows (exact)")
    data = np.stack([r[0] for r in results])  # (n_l, n_v, 3)
    LL, VV = np.meshgrid(ls, V, indexing="ij")
    chart = pd.DataFrame(
        dict(
            V=VV.ravel(),
            l=LL.ravel(),
            spectral_radius=np.full(LL.size, np.nan),
            growth_rate=data[..., 1].ravel(),
            frequency=data[..., 2].ravel(),
            stable=data[..., 0].ravel().astype(bool),
            exact=np.ones(LL.size, dtype=bool),
            steps_per_delay=np.zeros(LL.size, dtype=int),
        )
    )
    return chart, _boundaries(p, [row for r in results for row in r[1]], ls)


def _boundaries(p, rows, ls):
    """The boundaries table from the rows of every caster length, linked into curves."""
    cols_b = ["l", "V", "omega", "crossing", "V_exact", "omega_exact", "steps_per_delay", "inserted"]
    b = pd.DataFrame(rows, columns=cols_b).sort_values(["l", "V"], ignore_index=True)
    b["curve_id"] = link_curves(b, p.a, l_step=ls[1] - ls[0] if ls.size > 1 else np.inf)
    b["rel_error"] = b["V"] / b["V_exact"] - 1.0
    return b[["l", "V", "omega", "crossing", "curve_id", "V_exact", "omega_exact", "rel_error", "steps_per_delay", "inserted"]]


def _compute(model, settings, inputs, executor):
    chart, boundaries = compute_chart(model, settings, executor)
    return {"chart": chart, "boundaries": boundaries}


def _draw(config, out, inputs, name):
    from ..plotting import chart_figure

    return chart_figure(out["chart"], config.model, title=f"Linear stability chart: {config.name}")


STAGE = Stage(
    name="chart",
    reads=(),
    writes=("chart", "boundaries"),
    settings=chart_settings,
    compute=_compute,
    draw=_draw,
    figures=("chart",),
)
