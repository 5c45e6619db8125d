"""The chart's grid work, done on the worker processes: the semi-discretised spectral data at
one speed and all caster lengths (`column`), and the stability boundaries along one caster
length refined and polished on the exact D (`refine_row`). Free of pandas, so that the
workers' fork server of `shimmy chart` need not import it before it forks any worker."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import ChartSettings
from ..model import linear
from ..model.parameters import ModelParameters
from ..numerics.roots import sign_changes

NEUTRAL_TOL = 1e-9  # |growth rate| [1/s] below which a point counts as neutral, not unstable
EXACT_BRACKET = 0.02  # a missed exact crossing is bracketed within 2 % of its speed


@dataclass(frozen=True)
class ColumnTask:
    """The chart at one speed V [m/s] and all grid caster lengths ls [m]."""

    params: ModelParameters
    V: float
    ls: np.ndarray
    settings: ChartSettings


def column(task: ColumnTask):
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


def refine_row(task: RowTask):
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
