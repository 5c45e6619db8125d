"""Stage `chart`: linear stability chart of the rectilinear motion over (V, l).

Semi-discretisation of the linearised DDE on a grid; boundaries refined by root-finding on
the semi-discretised growth rate along each grid l and polished on the exact D(iω) = 0. A
stability change that the grid's sign changes miss (a lobe between two grid speeds) is found
from the exact crossings at that l and solved the same way (`inserted`).
Writes chart.parquet, boundaries.parquet and chart.png (PDF, SVG with --formats).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..config import ChartSettings, chart_settings
from ..executor import Executor
from ..model import linear
from ..model.parameters import ModelParameters
from ..numerics.linking import link_nearest
from ..numerics.roots import sign_changes
from .base import Stage

NEUTRAL_TOL = 1e-9  # |growth rate| [1/s] below which a point counts as neutral, not unstable
EXACT_BRACKET = 0.02  # a missed exact crossing is bracketed within 2 % of its speed


@dataclass(frozen=True)
class ColumnTask:
    """The chart at one speed V [m/s] and all grid caster lengths ls [m]."""

    params: ModelParameters
    V: float
    ls: np.ndarray
    settings: ChartSettings


def _column(task: ColumnTask):
    """(rows of spectral_data, steps per delay, rows (verdict, rate, frequency)) at one speed:
    the points within the margin of zero decided exactly (`decide_exactly`); elsewhere
    verdict EXACT_NOT_ASKED and the semi-discretised values."""
    p, s = task.params, task.settings
    steps = linear.semi_discretisation_steps(p, task.V, task.ls, s.steps_per_period, s.min_steps_per_delay)
    data = linear.spectral_data(p, task.V, task.ls, steps, s.method)
    decided = np.column_stack([np.full(task.ls.size, EXACT_NOT_ASKED), data[:, 1], data[:, 2]])
    for i in np.flatnonzero(np.abs(data[:, 1]) < s.exact_margin):
        decided[i] = decide_exactly(p, task.V, task.ls[i], data[i, 1] + 1j * data[i, 2])
    return data, steps, decided


EXACT_NOT_ASKED, EXACT_UNSTABLE, EXACT_STABLE, EXACT_NEUTRAL = 0, 1, 2, 3


def decide_exactly(p, V, l, guess):
    """(verdict, growth rate [1/s], frequency [rad/s]) at one grid point by the exact D: the
    verdict from the certified count of roots with Re λ > 0 (`linear.unstable_root_count`),
    the rate the root Newton reaches from the semi-discretised one (kept only where its sign
    agrees with the count; else the semi-discretised value stays, the verdict is the count's)."""
    count = linear.unstable_root_count(p, V, l)
    if count is None:  # a root on the imaginary axis
        return EXACT_NEUTRAL, 0.0, abs(guess.imag)
    lam = linear.polish_roots(p, [guess], V, l)[0]
    if np.isfinite(lam) and (lam.real > 0) == (count > 0) and abs(lam - guess) < 0.1 * max(1.0, abs(guess)):
        guess = lam
    return (EXACT_UNSTABLE if count else EXACT_STABLE), guess.real, abs(guess.imag)


@dataclass(frozen=True)
class RowTask:
    """Boundary refinement along one caster length l [m]: the grid speeds V, growth rates g
    [1/s] and steps per delay there."""

    params: ModelParameters
    l: float
    V: np.ndarray
    g: np.ndarray
    steps: np.ndarray
    settings: ChartSettings
    omega: np.ndarray | None = None  # the grid's frequencies [rad/s]: with g, guesses for the fast method


def _refine_row(task: RowTask):
    """Boundary points along one caster length l: list of dicts.

    Each sign change of the grid's growth rate is bracketed, then the crossing is solved on
    the semi-discretised map at refine_factor times the grid resolution (Newton on its
    characteristic value, O(r) per evaluation, from the exact crossing where one lies in the
    bracket). The result is polished on the exact D for comparison.
    """
    p, l, V, g, steps = task.params, task.l, task.V, task.g, task.steps
    rows = []
    if np.all(np.abs(g) < NEUTRAL_TOL):
        return rows  # a neutral line (l = a without damping): no crossings to refine

    def r_at(v):  # the grid resolution at or below v
        return int(steps[max(np.searchsorted(V, v, side="right") - 1, 0)])

    fast = task.settings.method == "fast" and task.omega is not None

    def exponent(v, r):
        """The grid point's nearest exponent seeds the fast method."""
        guess = None
        if fast:
            k = int(np.argmin(np.abs(V - v)))
            guess = complex(g[k], task.omega[k])
        return linear.growth_rate(p, v, l, r, guess=guess)

    # the exact crossings of D(iω) = 0 at this l: Newton's start where one lies in a bracket
    exact = linear.exact_boundaries(p, l, V[0], V[-1])
    # a root pair between two grid speeds (no sign change on the grid) is left to
    # _missed_crossings, which brackets it from the exact crossings
    for i in sign_changes(g, zero_tol=NEUTRAL_TOL):
        lo, hi, r = V[i], V[i + 1], int(steps[i])
        # the grid's exponents where they were found at this resolution (always at lo)
        lam_lo = complex(g[i], task.omega[i]) if task.omega is not None else exponent(lo, r)
        lam_hi = complex(g[i + 1], task.omega[i + 1]) if task.omega is not None and steps[i + 1] == r else exponent(hi, r)
        if lam_lo.real * lam_hi.real >= 0:
            continue  # the sign change was an artefact of a change of resolution
        inside = [(v, w) for v, w in exact if lo <= v <= hi]
        guess = inside[0] if len(inside) == 1 else None
        rows.append(_solved_row(p, l, lo, hi, lam_lo, lam_hi, r, r * task.settings.refine_factor, fast, False, guess=guess))
    return rows + _missed_crossings(task, rows, exponent, r_at, fast, exact)


def _solved_row(p, l, lo, hi, lam_lo, lam_hi, r, r_ref, fast, inserted, fallback=(np.nan, np.nan), guess=None):
    """A boundaries row: the crossing in [lo, hi] solved on the map (`linear.solve_crossing`,
    Newton from guess where given), polished on the exact D (fallback where that fails)."""
    v_sd, omega_sd, r_used = linear.solve_crossing(p, l, lo, hi, lam_lo, lam_hi, r, r_ref, fast, guess)
    polished = linear.polish_boundary(p, v_sd, omega_sd, l)
    v_ex, w_ex = polished if polished else fallback
    crossing = 1 if lam_lo.real < 0 else -1
    return dict(
        l=l, V=v_sd, omega=omega_sd, crossing=crossing, V_exact=v_ex, omega_exact=w_ex, steps_per_delay=r_used, inserted=inserted
    )


def _missed_crossings(task: RowTask, rows, exponent, r_at, fast, exact):
    """Stability changes between grid speeds that the grid's sign changes did not show (a lobe
    narrower than the grid step, with no grid point inside): every exact crossing of D(iω) = 0
    at this l (exact: the Hopf curves' crossings, `linear.exact_boundaries`) that no row found is
    bracketed between the neighbouring exact crossings (at most EXACT_BRACKET relative away);
    where the semi-discretised growth rate at the refined resolution changes sign across it,
    the crossing is solved there and marked `inserted`."""
    p, l, V = task.params, task.l, task.V
    found = [r["V_exact"] for r in rows]
    out = []
    for k, (v_e, w_e) in enumerate(exact):
        if any(abs(v - v_e) <= 1e-6 * v_e for v in found):
            continue
        lo = max(v_e * (1 - EXACT_BRACKET), (exact[k - 1][0] + v_e) / 2 if k else V[0], V[0])
        hi = min(v_e * (1 + EXACT_BRACKET), (exact[k + 1][0] + v_e) / 2 if k + 1 < len(exact) else V[-1], V[-1])
        r = r_at(v_e) * task.settings.refine_factor  # a lobe this narrow may need the finer map
        lam_lo, lam_hi = exponent(lo, r), exponent(hi, r)
        if lam_lo.real * lam_hi.real >= 0:
            continue  # no change of stability: another root is unstable on both sides
        out.append(_solved_row(p, l, lo, hi, lam_lo, lam_hi, r, r, fast, True, fallback=(v_e, w_e)))
    return out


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
    # Low speeds (long delays) cost most: start them first for load balance.
    order = np.argsort(V)
    cols = executor.map(_column, [ColumnTask(p, V[j], ls, settings) for j in order], "chart grid")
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
    rows = [r for row in executor.map(_refine_row, tasks, "boundaries") for r in row]
    cols_b = ["l", "V", "omega", "crossing", "V_exact", "omega_exact", "steps_per_delay", "inserted"]
    b = pd.DataFrame(rows, columns=cols_b).sort_values(["l", "V"], ignore_index=True)
    b["curve_id"] = link_curves(b, p.a, l_step=ls[1] - ls[0] if ls.size > 1 else np.inf)
    b["rel_error"] = b["V"] / b["V_exact"] - 1.0
    return chart, b[
        ["l", "V", "omega", "crossing", "curve_id", "V_exact", "omega_exact", "rel_error", "steps_per_delay", "inserted"]
    ]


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
