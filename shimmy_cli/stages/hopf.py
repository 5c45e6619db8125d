"""Stage `hopf`: criticality of the non-smooth Hopf bifurcation along the chart's boundaries.

Reads boundaries.parquet (and chart.parquet for the figure's background). For every boundary
point: the critical frequency ω and μ'(V_cr) = d Re λ / dV from the exact D, δ by first-harmonic
balance on the nonlinear contact model, the criticality and the cone slope dψ_max/dV = -μ'/δ of
the emerging cycles (cycles exist where sign(V - V_cr) = sign(cone_slope)). Writes hopf.parquet
and hopf.png (PDF, SVG with --formats).
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from ..config import HopfSettings, hopf_settings
from ..executor import Executor
from ..model import hopf, linear
from ..model.parameters import ModelParameters
from .base import Stage

COLUMNS = ["l", "V", "omega", "dmu_dV", "delta", "criticality", "cone_slope", "curve_id"]


def hopf_point(p: ModelParameters, l, V, omega, s: HopfSettings):
    """dict of the Hopf quantities at one boundary point (V, ω) polished on the exact D."""
    polished = linear.polish_boundary(p, V, omega, l)
    if polished is None:
        return None
    V, omega = polished
    dmu, delta, cone = hopf.hopf_quantities(p, V, l, omega, s.amplitude, s.tips_per_patch)
    return dict(
        l=l,
        V=V,
        omega=omega,
        dmu_dV=dmu,
        delta=delta,
        criticality=hopf.criticality(delta, s.neutral_tol),
        cone_slope=cone,
    )


@dataclass(frozen=True)
class HopfTask:
    """Boundary points (l, V, ω, curve_id) whose Hopf quantities one worker computes."""

    params: ModelParameters
    rows: tuple
    settings: HopfSettings


def _chunk(task: HopfTask):
    out = []
    for l, V, omega, curve in task.rows:
        point = hopf_point(task.params, l, V, omega, task.settings)
        if point is not None:
            out.append(point | {"curve_id": int(curve)})
    return out


def compute_hopf(p: ModelParameters, boundaries: pd.DataFrame, s: HopfSettings, executor: Executor | None = None):
    """hopf DataFrame for every boundary point. Pure: no files."""
    executor = executor or Executor()
    V = boundaries["V_exact"].fillna(boundaries["V"])
    omega = boundaries["omega_exact"].fillna(boundaries["omega"])
    rows = list(zip(boundaries["l"], V, omega, boundaries["curve_id"], strict=True))
    chunks = [tuple(rows[i : i + 20]) for i in range(0, len(rows), 20)]
    parts = executor.map(_chunk, [HopfTask(p, c, s) for c in chunks], "hopf")
    return pd.DataFrame([r for part in parts for r in part], columns=COLUMNS)


def _compute(model, settings, inputs, executor):
    return {"hopf": compute_hopf(model, inputs["chart"]["boundaries"], settings, executor)}


def _draw(config, out, inputs, name):
    from ..plotting import hopf_figure

    chart = inputs["chart"]["chart"]
    return hopf_figure(chart, out["hopf"], config.model, title=f"Hopf criticality: {config.name}")


STAGE = Stage(
    name="hopf",
    reads=("chart",),
    writes=("hopf",),
    settings=hopf_settings,
    compute=_compute,
    draw=_draw,
    figures=("hopf",),
    describe=lambda settings, inputs: {"chart_settings": inputs["chart"].settings},
)
