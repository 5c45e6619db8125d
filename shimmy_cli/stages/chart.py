"""Stage `chart`: linear stability chart of the rectilinear motion over (V, l).

Semi-discretisation of the linearised DDE on a grid; boundaries refined by root-finding on
the semi-discretised growth rate along each grid l and polished on the exact D(iω) = 0.
Writes chart.parquet, boundaries.parquet and chart.png/.pdf.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from .. import __version__, store
from ..config import ChartSettings, Config
from ..model import linear
from ..model.parameters import ModelParameters

NEUTRAL_TOL = 1e-9  # |growth rate| [1/s] below which a point counts as neutral, not unstable
_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def spectral_data(p: ModelParameters, towing_speed: float, caster_lengths, steps) -> np.ndarray:
    """Rows (spectral radius, growth rate [1/s], frequency [rad/s]) at one V and many l.

    Maps with equal step counts are stacked so that LAPACK sees them in one call.
    """
    caster_lengths, steps = np.asarray(caster_lengths, float), np.asarray(steps, int)
    out = np.empty((caster_lengths.size, 3))
    for r in np.unique(steps):
        idx = np.flatnonzero(steps == r)
        maps = [linear.semi_discretised_map(p, towing_speed, caster_lengths[i], int(r))[0] for i in idx]
        z = np.linalg.eigvals(np.stack(maps))
        zk = z[np.arange(idx.size), np.argmax(np.abs(z), axis=1)]
        h = 2.0 * p.a / towing_speed / r
        out[idx, 0] = np.abs(zk)
        out[idx, 1] = np.log(np.abs(zk)) / h
        out[idx, 2] = np.abs(np.angle(zk)) / h
    return out


def growth_rate(p: ModelParameters, towing_speed: float, caster_length: float, steps: int):
    """Rightmost semi-discretised exponent λ (Im λ ≥ 0) at one (V, l) with r steps per delay."""
    row = spectral_data(p, towing_speed, [caster_length], [steps])[0]
    return complex(row[1], row[2])


def _column(task):
    p, V, ls, settings = task
    steps = linear.semi_discretisation_steps(p, V, ls, settings.steps_per_period, settings.min_steps_per_delay)
    return spectral_data(p, V, ls, steps), steps


def _golden_flip(f, lo, hi, sign, max_iter=20):
    """Search (lo, hi) for x where sign * f(x) < 0, by golden-section on -sign * f."""
    a, b = lo, hi
    c, d = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    fc, fd = -sign * f(c), -sign * f(d)
    for _ in range(max_iter):
        if fc > 0:
            return c
        if fd > 0:
            return d
        if fc > fd:
            b, d, fd = d, c, fc
            c = b - _GOLDEN * (b - a)
            fc = -sign * f(c)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLDEN * (b - a)
            fd = -sign * f(d)
    return None


def _brackets(V, g, f):
    """Intervals of V with one sign change of the growth rate: grid sign changes, plus a
    pair around each grid extremum nearer to zero than the growth rate varies over one grid
    step, where a golden-section search finds the other sign (a lobe between grid points)."""
    s = np.where(np.abs(g) < NEUTRAL_TOL, 0.0, np.sign(g))
    out = [(V[i], V[i + 1]) for i in range(len(V) - 1) if s[i] * s[i + 1] < 0]
    for i in range(1, len(V) - 1):
        if s[i] == 0 or not (s[i - 1] == s[i] == s[i + 1]):
            continue
        if not (s[i] * g[i] <= s[i] * g[i - 1] and s[i] * g[i] <= s[i] * g[i + 1]):
            continue  # not the grid point closest to zero among its neighbours
        if abs(g[i]) > max(abs(g[i + 1] - g[i]), abs(g[i - 1] - g[i])):
            continue  # zero is further away than the growth rate varies over one grid step
        x = _golden_flip(f, V[i - 1], V[i + 1], s[i])
        if x is not None:
            out += [(V[i - 1], x), (x, V[i + 1])]
    return sorted(out)


def _solve_crossing(p, l, lo, hi, lam_lo, lam_hi, r, r_ref):
    """(V, ω, steps) of the crossing in [lo, hi]: Newton on the map at r_ref steps per delay
    from the interpolated guess; if that fails or leaves the bracket, Brent's method on the
    growth rate at r steps, then Newton at r_ref from there (kept if it stays close)."""
    frac = lam_lo.real / (lam_lo.real - lam_hi.real)
    omega = (lam_hi if lam_lo.real < 0 else lam_lo).imag  # the crossing mode is rightmost on the unstable side
    found = linear.semi_discretised_boundary(p, lo + frac * (hi - lo), omega, l, r_ref)
    if found is not None and lo <= found[0] <= hi:
        return (*found, r_ref)
    v_grid = brentq(lambda v: growth_rate(p, v, l, r).real, lo, hi, xtol=1e-10, rtol=1e-10)
    omega_grid = growth_rate(p, v_grid, l, r).imag
    found = linear.semi_discretised_boundary(p, v_grid, omega_grid, l, r_ref)
    if found is not None and abs(found[0] / v_grid - 1) < 0.05:
        return (*found, r_ref)
    return v_grid, omega_grid, r


def _refine_row(task):
    """Boundary points along one caster length l: list of dicts.

    Each sign change of the grid's growth rate is bracketed, then the crossing is solved on
    the semi-discretised map at refine_factor times the grid resolution (Newton on its
    characteristic value, O(r) per evaluation). The result is polished on the exact D for
    comparison.
    """
    p, l, V, g, steps, settings = task
    rows = []
    if np.all(np.abs(g) < NEUTRAL_TOL):
        return rows  # a neutral line (l = a without damping): no crossings to refine

    def r_at(v):  # the grid resolution at or below v
        return int(steps[max(np.searchsorted(V, v, side="right") - 1, 0)])

    for lo, hi in _brackets(V, g, lambda v: growth_rate(p, v, l, r_at(v)).real):
        r = r_at(lo)
        lam_lo, lam_hi = growth_rate(p, lo, l, r), growth_rate(p, hi, l, r)
        if lam_lo.real * lam_hi.real >= 0:
            continue  # the sign change was an artefact of a change of resolution
        v_sd, omega_sd, r_used = _solve_crossing(p, l, lo, hi, lam_lo, lam_hi, r, r * settings.refine_factor)
        exact = linear.polish_boundary(p, v_sd, omega_sd, l)
        v_ex, w_ex = exact if exact else (np.nan, np.nan)
        crossing = 1 if lam_lo.real < 0 else -1
        rows.append(dict(l=l, V=v_sd, omega=omega_sd, crossing=crossing, V_exact=v_ex, omega_exact=w_ex, steps_per_delay=r_used))
    return rows


def link_curves(b: pd.DataFrame, contact_half_length: float, max_phase_jump=1.0, max_rel_dv=0.25) -> np.ndarray:
    """Curve ids joining boundary points of neighbouring grid l, by nearest delay phase
    φ = 2aω/V (continuous along a curve) and speed. Returns an id per row of `b`."""
    ids = np.full(len(b), -1)
    if b.empty:
        return ids
    phase = (2.0 * contact_half_length * b["omega"] / b["V"]).to_numpy()
    ls = np.sort(b["l"].unique())
    active: dict[int, int] = {}  # curve id -> row index of its last point
    next_id = 0
    for li in ls:
        rows = np.flatnonzero(b["l"].to_numpy() == li)
        pairs = []
        for row in rows:
            for cid, last in active.items():
                dphi = abs(phase[row] - phase[last])
                dv = abs(b["V"].iat[row] - b["V"].iat[last]) / b["V"].iat[last]
                if dv <= max_rel_dv:
                    pairs.append((dphi / max_phase_jump + dv / max_rel_dv, row, cid))
        new_active, used_rows, used_ids = {}, set(), set()
        for _, row, cid in sorted(pairs):
            if row in used_rows or cid in used_ids:
                continue
            ids[row] = cid
            new_active[cid] = row
            used_rows.add(row)
            used_ids.add(cid)
        for row in rows:
            if row not in used_rows:
                ids[row] = next_id
                new_active[next_id] = row
                next_id += 1
        active = new_active
    return ids


def compute_chart(p: ModelParameters, settings: ChartSettings, jobs: int = 2, progress: bool = True, version: str = __version__):
    """(chart, boundaries) DataFrames for the grid of `settings`. Pure: no files."""
    V = np.linspace(settings.v_min, settings.v_max, settings.n_v)
    ls = np.linspace(settings.l_min, settings.l_max, settings.n_l)
    # Low speeds (long delays) cost most: start them first for load balance.
    order = np.argsort(V)
    cols = store.parallel_map(_column, [(p, V[j], ls, settings) for j in order], jobs, "chart grid", progress)
    data = np.empty((settings.n_l, settings.n_v, 3))
    steps = np.empty((settings.n_l, settings.n_v), dtype=int)
    for j, (vals, st) in zip(order, cols, strict=True):
        data[:, j, :], steps[:, j] = vals, st
    LL, VV = np.meshgrid(ls, V, indexing="ij")
    chart = pd.DataFrame(
        dict(
            V=VV.ravel(),
            l=LL.ravel(),
            spectral_radius=data[..., 0].ravel(),
            growth_rate=data[..., 1].ravel(),
            frequency=data[..., 2].ravel(),
            stable=(data[..., 1] < -NEUTRAL_TOL).ravel(),
            steps_per_delay=steps.ravel(),
        )
    )
    tasks = [(p, ls[i], V, data[i, :, 1], steps[i], settings) for i in range(settings.n_l)]
    rows = [r for row in store.parallel_map(_refine_row, tasks, jobs, "boundaries", progress) for r in row]
    cols_b = ["l", "V", "omega", "crossing", "V_exact", "omega_exact", "steps_per_delay"]
    b = pd.DataFrame(rows, columns=cols_b).sort_values(["l", "V"], ignore_index=True)
    b["curve_id"] = link_curves(b, p.a)
    b["rel_error"] = b["V"] / b["V_exact"] - 1.0
    return chart, b[["l", "V", "omega", "crossing", "curve_id", "V_exact", "omega_exact", "rel_error", "steps_per_delay"]]


@dataclass
class ChartRun:
    chart: pd.DataFrame
    boundaries: pd.DataFrame
    paths: list[Path]
    from_cache: bool


def run_chart(
    config: Config, settings: ChartSettings, out_dir, jobs: int = 2, use_cache: bool = True, progress: bool = True
) -> ChartRun:
    """Compute (or load from the cache) the chart and write its files into out_dir."""
    from ..plotting import chart_figure

    cached = store.memory(use_cache).cache(compute_chart, ignore=["jobs", "progress"])
    args = (config.model, settings)
    from_cache = use_cache and cached.check_call_in_cache(*args)
    chart, boundaries = cached(*args, jobs=jobs, progress=progress)
    out = Path(out_dir)
    meta = store.run_metadata("chart", config, settings.as_dict())
    paths = [
        store.write_table(chart, out / "chart.parquet", meta),
        store.write_table(boundaries, out / "boundaries.parquet", meta),
    ]
    fig = chart_figure(chart, boundaries, config.model, title=f"Linear stability chart: {config.name}")
    paths += store.save_figure(fig, out / "chart")
    return ChartRun(chart, boundaries, paths, bool(from_cache))
