"""Stage `curves`: the two-parameter picture as curves in (V, l).

Reads chart.parquet / boundaries.parquet (the window, and the cross-check) and hopf.parquet
(the settings of δ). Traces every Hopf curve on the exact D(iω; V, l) = 0
(`model.hopf_curves`), and along it: ω, the crossing direction (sign of d Re λ / dV at fixed
l), δ, the criticality and the cone slope by the Hopf stage's method. Codimension-two points:
degenerate_hopf (δ changes sign), hopf_hopf (two curves cross), neutral_line (a curve meets
l = a without joint damping). The semi-discretised chart is checked against the curves: every
chart boundary point lies on a curve, and every crossing of a curve at a chart level that
changes stability is a chart boundary point.

Writes hopf_curves.parquet, codim2.parquet, chart_check.parquet and hopf_curves.png (PDF, SVG with --formats).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..analysis.windows import curve_window
from ..config import CurveSettings, HopfSettings, curve_settings
from ..errors import ShimmyInputError
from ..executor import Executor
from ..model import hopf, linear
from ..model import hopf_curves as hc
from ..model.parameters import ModelParameters
from ..numerics.roots import sign_changes
from .base import Stage

CURVE_COLUMNS = ["curve_id", "point", "V", "l", "omega", "phi", "crossing", "dmu_dV", "delta", "criticality", "cone_slope"]
CODIM2_COLUMNS = ["kind", "V", "l", "omega", "curve_id", "omega_2", "curve_id_2"]
CHECK_COLUMNS = [
    "l",
    "V_curve",
    "omega",
    "curve_id",
    "V_chart",
    "V_chart_exact",
    "chart_rel_error",
    "in_chart",
    "on_curve",
    "changes_stability",
]
MAX_PHASE = 4000.0  # rad: the phase scan's length (2e6 samples per level) at the lowest speed
SAME_CROSSING = 1e-6  # relative difference in V below which a chart point and a curve crossing are the same


@dataclass(frozen=True)
class QuantityTask:
    """Hopf points (V, l, ω) whose δ one worker computes."""

    params: ModelParameters
    points: tuple
    settings: HopfSettings


def _quantities(task: QuantityTask):
    s = task.settings
    return [hopf.hopf_quantities(task.params, V, l, w, s.amplitude, s.tips_per_patch) for V, l, w in task.points]


def _start_quantities(p, curves, hs: HopfSettings, executor: Executor):
    """Start (μ', δ, cone slope) at every point of the curves on the workers; returns the
    function that waits for them (one list per chunk of 25 points)."""
    points = [(float(V), float(l), float(w)) for c in curves for V, l, w in zip(c.V, c.l, c.omega, strict=True)]
    chunks = [tuple(points[i : i + 25]) for i in range(0, len(points), 25)]
    return executor.submit(_quantities, [QuantityTask(p, c, hs) for c in chunks], "hopf curves: δ")


def _curve_table(curves, parts, hs: HopfSettings) -> pd.DataFrame:
    q = np.array([row for part in parts for row in part]).reshape(-1, 3)
    rows, k = [], 0
    for c_id, c in enumerate(curves):
        n = len(c.V)
        dmu, delta, cone = q[k : k + n].T
        c.data["delta"] = delta
        k += n
        rows.append(
            pd.DataFrame(
                dict(
                    curve_id=c_id,
                    point=np.arange(n),
                    V=c.V,
                    l=c.l,
                    omega=c.omega,
                    phi=c.phi,
                    crossing=np.sign(dmu).astype(int),
                    dmu_dV=dmu,
                    delta=delta,
                    criticality=[hopf.criticality(d, hs.neutral_tol) for d in delta],
                    cone_slope=cone,
                )
            )
        )
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(columns=CURVE_COLUMNS)


@dataclass(frozen=True)
class DegenerateTask:
    """The chord `change` of curve `curve_id` (δ known along it), on which δ changes sign."""

    params: ModelParameters
    curve: hc.HopfCurve
    curve_id: int
    change: int
    settings: HopfSettings


def _degenerate(task: DegenerateTask) -> list[dict]:
    p, hs = task.params, task.settings

    def delta(V, l, w):
        return hopf.hopf_quantities(p, V, l, w, hs.amplitude, hs.tips_per_patch)[1]

    return hc.degenerate_hopf_points(p, task.curve, task.curve_id, delta, changes=[task.change])


def _codim2(p, curves, hs: HopfSettings, rows: list, executor: Executor) -> pd.DataFrame:
    """rows (the hopf_hopf and neutral_line points) and the degenerate Hopf points (δ along
    the curves known), one worker task for each chord where δ changes sign."""
    tasks = [DegenerateTask(p, c, c_id, int(i), hs) for c_id, c in enumerate(curves) for i in sign_changes(c.data["delta"])]
    for found in executor.map(_degenerate, tasks, "degenerate Hopf points"):
        rows += found
    return pd.DataFrame(rows, columns=CODIM2_COLUMNS)


def chart_check(p, curves, boundaries: pd.DataFrame, chart: dict, window: hc.Window) -> pd.DataFrame:
    """The chart's boundary points against the curves' crossings at every chart level l
    within both windows: a row per crossing (in_chart: the chart found it; changes_stability:
    the crossing root is the dominant one on both sides, so the chart must find it) and a row
    per chart point that no curve passes through (on_curve False)."""
    v_lo, v_hi = max(window.v_min, chart["v_min"]), min(window.v_max, chart["v_max"])
    levels = np.linspace(chart["l_min"], chart["l_max"], int(chart["n_l"]))
    b_l, b_V, b_exact = (boundaries[k].to_numpy(float) for k in ("l", "V", "V_exact"))
    b_error, b_omega = boundaries["rel_error"].to_numpy(float), boundaries["omega_exact"].to_numpy(float)
    rows = []
    for l in levels[(levels >= window.l_min) & (levels <= window.l_max)]:
        at = np.flatnonzero(np.abs(b_l - l) <= 1e-12)  # the chart's boundary points at this level
        used = set()
        for V, w, c_id in hc.crossings_at(p, curves, float(l)):
            if not v_lo <= V <= v_hi:
                continue
            match = at[np.abs(b_exact[at] - V) <= SAME_CROSSING * V]
            row = dict(l=float(l), V_curve=V, omega=w, curve_id=c_id, on_curve=True)
            if match.size:
                m = int(match[0])
                used.add(m)
                row |= dict(V_chart=b_V[m], V_chart_exact=b_exact[m], chart_rel_error=b_error[m], in_chart=True)
                row["changes_stability"] = True
            else:
                steps = int(linear.semi_discretisation_steps(p, V, l, chart["steps_per_period"], chart["min_steps_per_delay"]))
                sides = [linear.crossing_is_dominant(p, V * f, w, l, steps) for f in (1 - 2e-3, 1 + 2e-3)]
                row |= dict(
                    V_chart=np.nan, V_chart_exact=np.nan, chart_rel_error=np.nan, in_chart=False, changes_stability=all(sides)
                )
            rows.append(row)
        for m in at:
            if m not in used and v_lo <= b_exact[m] <= v_hi:
                rows.append(
                    dict(
                        l=float(l),
                        V_curve=np.nan,
                        omega=b_omega[m],
                        curve_id=-1,
                        V_chart=b_V[m],
                        V_chart_exact=b_exact[m],
                        chart_rel_error=b_error[m],
                        in_chart=True,
                        on_curve=False,
                        changes_stability=True,
                    )
                )
    return pd.DataFrame(rows, columns=CHECK_COLUMNS)


def compute_curves(p: ModelParameters, s: CurveSettings, chart: dict, boundaries, hs: HopfSettings, executor=None):
    """{hopf_curves, codim2, chart_check} DataFrames; chart: the chart stage's settings. Pure."""
    executor = executor or Executor()
    window = curve_window(s, chart)
    if window.v_max <= window.v_min or window.l_max <= window.l_min:
        raise ShimmyInputError(
            f"[curves] the window V = {window.v_min:g}-{window.v_max:g} m/s, l = {window.l_min:g}-{window.l_max:g} m is empty"
        )
    if hc.phase_range(p, window) > MAX_PHASE:
        raise ShimmyInputError(
            f"[curves] v_min = {window.v_min!r} m/s: delay phases up to {hc.phase_range(p, window):.3g} rad to scan "
            f"(at most {MAX_PHASE:g}); raise v_min"
        )
    traced = hc.trace_hopf_curves(p, window, step_max=s.step_max, n_l_levels=s.l_levels, n_phi_levels=s.phi_levels)
    curves = [hc.resample(c, s.max_gap, p, s.max_sag) for c in traced]
    quantities = _start_quantities(p, curves, hs, executor)  # δ on the workers while this process checks
    check = chart_check(p, curves, boundaries, chart, window)
    crossings = hc.hopf_hopf_points(p, curves) + hc.neutral_line_points(p, curves)
    table = _curve_table(curves, quantities(), hs)
    return {"hopf_curves": table[CURVE_COLUMNS], "codim2": _codim2(p, curves, hs, crossings, executor), "chart_check": check}


def _compute(model, settings, inputs, executor):
    chart = inputs["chart"]
    return compute_curves(
        model, settings, chart.settings, chart["boundaries"], inputs["hopf"].settings_as(HopfSettings), executor
    )


def _draw(config, out, inputs, name):
    from ..plotting import curves_figure

    chart = inputs["chart"]
    title = f"Hopf curves: {config.name}"
    return curves_figure(out["hopf_curves"], out["codim2"], None, chart["chart"], config.model, title)


STAGE = Stage(
    name="curves",
    reads=("chart", "hopf"),
    writes=("hopf_curves", "codim2", "chart_check"),
    settings=curve_settings,
    compute=_compute,
    draw=_draw,
    figures=("hopf_curves",),
)
