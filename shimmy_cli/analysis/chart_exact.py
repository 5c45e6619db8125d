"""The chart of a model without the semi-discretisation's state-space form (the string with a
tread, whose point entering the patch is an algebraic functional of the patch: a renewal
equation), from its exact characteristic function alone, one caster length per task: the
stability changes are the exact crossings of D(iω) = 0 along V (`linear.exact_boundaries`,
the Hopf set's delay-phase scan), the count at the lowest speed is certified by the argument
principle (`linear.unstable_pairs_at`), and the rightmost root at each grid speed is followed
by Newton from the previous speed's leading roots (the growth rate the figure shades).
Free of pandas, as `chart_grid`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import linear

LEADING = 4  # roots followed from one grid speed to the next


@dataclass(frozen=True)
class ExactRowTask:
    """The chart along one caster length l [m] at the grid speeds V [m/s]."""

    params: object
    l: float
    V: np.ndarray


def _roots(p, V, l, seeds):
    """Distinct roots (Im λ ≥ 0) Newton reaches from the seeds, by decreasing Re λ."""
    found = linear.polish_roots(p, np.asarray(seeds, dtype=complex), V, l) if len(seeds) else np.array([])
    roots: list[complex] = []
    for lam in found:
        if np.isfinite(lam):
            lam = complex(lam.real, abs(lam.imag))
            if all(abs(lam - r) > 1e-6 * max(1.0, abs(lam)) for r in roots):
                roots.append(lam)
    return sorted(roots, key=lambda r: -r.real)


def exact_row(task: ExactRowTask):
    """(rows (stable, growth rate [1/s], frequency [rad/s]) at the grid speeds, boundary rows).
    A grid point's verdict is the certified pair count (`linear.unstable_pair_counts`: the
    count at the lowest speed changed at every exact crossing); its rate is the rightmost root
    found (where Newton's rate disagrees with the count, the roots are searched afresh)."""
    p, l, V = task.params, float(task.l), np.asarray(task.V, dtype=float)
    crossings = linear.exact_boundaries(p, l, float(V[0]), float(V[-1]))
    changes = [int(np.sign(linear.speed_sensitivity(p, 1j * w, v, l).real)) for v, w in crossings]
    counts = np.full(V.shape, linear.unstable_pairs_at(p, float(V[0]), l))
    for (v, _), change in zip(crossings, changes, strict=True):
        counts[V > v] += change
    out = np.empty((V.size, 3))
    seeds: list[complex] = []
    for j, v in enumerate(V):
        near = [1j * w for vc, w in crossings if V[max(j - 1, 0)] <= vc <= v]  # a root just crossed
        roots = _roots(p, v, l, seeds + near)
        if not roots or (roots[0].real > 0) != (counts[j] > 0):
            roots = linear.characteristic_roots(p, v, l)
        lam = roots[0] if roots else complex(np.nan, np.nan)
        out[j] = counts[j] == 0, lam.real, lam.imag
        seeds = roots[:LEADING]
    rows = [
        dict(l=l, V=v, omega=w, crossing=change, V_exact=v, omega_exact=w, steps_per_delay=0, inserted=False)
        for (v, w), change in zip(crossings, changes, strict=True)
    ]
    return out, rows
