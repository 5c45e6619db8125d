"""Bracketing sign changes of a sampled scalar function (generic, no physics)."""

from __future__ import annotations

import numpy as np


def sign_changes(g, zero_tol=0.0) -> np.ndarray:
    """The indices i at which the samples g change sign between i and i + 1 (|g| < zero_tol: no sign)."""
    g = np.asarray(g, dtype=float)
    s = np.where(np.abs(g) < zero_tol, 0.0, np.sign(g))
    return np.flatnonzero(s[:-1] * s[1:] < 0)


def brentq(f, lo, hi, xtol=1e-12, rtol=1e-12) -> float:
    """The root of a scalar f in [lo, hi] (f(lo), f(hi) of opposite signs) by `bracketed_roots`
    to xtol + rtol |x|: scipy.optimize's brentq without its import (about 0.5 s, which each
    worker of a chart would pay). ValueError where f does not change sign."""
    root = bracketed_roots(lambda x, k: np.array([f(float(v)) for v in x]), [lo], [hi], xtol=xtol, rtol=rtol)[0]
    if not np.isfinite(root):
        raise ValueError(f"f does not change sign on [{lo}, {hi}]")
    return float(root)


def bracketed_roots(f, lo, hi, xtol=1e-14, rtol=1e-14, max_iter=200) -> np.ndarray:
    """A root in each bracket [lo_k, hi_k] (f(lo_k), f(hi_k) of opposite signs), all brackets
    at once: f(x, k) evaluates the function of bracket k at x for arrays x, k. Regula falsi with
    the Illinois modification (superlinear, and the bracket shrinks from both ends), a
    bisection wherever the secant point falls outside the bracket; each bracket stops once its
    width is at most xtol + rtol |x| (as in Brent's method) or f vanishes. nan where f does not
    change sign or is not finite."""
    a, b = np.array(lo, dtype=float), np.array(hi, dtype=float)
    k = np.arange(a.size)
    fa, fb = np.asarray(f(a, k), dtype=float), np.asarray(f(b, k), dtype=float)
    root = np.where(fa == 0, a, np.where(fb == 0, b, np.nan))
    active = np.flatnonzero((fa * fb < 0) & np.isfinite(fa) & np.isfinite(fb))
    kept = np.zeros(a.size, dtype=int)  # the end kept by the last step: -1 a, +1 b
    for _ in range(max_iter):
        if active.size == 0:
            break
        i = active
        with np.errstate(divide="ignore", invalid="ignore"):
            xi = (a[i] * fb[i] - b[i] * fa[i]) / (fb[i] - fa[i])
        outside = ~((xi > np.minimum(a[i], b[i])) & (xi < np.maximum(a[i], b[i])))
        xi[outside] = 0.5 * (a[i] + b[i])[outside]
        fx = np.asarray(f(xi, i), dtype=float)
        bad = ~np.isfinite(fx)
        with_b = (np.sign(fx) == np.sign(fb[i])) & ~bad
        with_a = ~with_b & ~bad & (fx != 0)
        jb, ja = i[with_b], i[with_a]
        b[jb], fb[jb] = xi[with_b], fx[with_b]
        fa[jb[kept[jb] == 1]] /= 2  # b moved twice in a row: halve the stale end's value
        kept[jb] = 1
        a[ja], fa[ja] = xi[with_a], fx[with_a]
        fb[ja[kept[ja] == -1]] /= 2
        kept[ja] = -1
        zero = fx == 0
        root[i[zero]] = xi[zero]
        narrow = np.abs(b[i] - a[i]) <= xtol + rtol * np.abs(xi)
        root[i[narrow & ~zero & ~bad]] = xi[narrow & ~zero & ~bad]
        active = i[~(zero | narrow | bad)]
    return root


def zeros_inside(f, corners, samples_per_edge, max_turn=np.pi / 4, max_rounds=40) -> int | None:
    """The number of zeros (with multiplicity) of an analytic f inside the closed polygon
    `corners` (counter-clockwise, complex; the last corner joins the first), by the argument
    principle: the winding of f along the edges, sampled until every step turns f by at most
    max_turn and agrees with the turns to and from its midpoint (a step refined where it does
    not). samples_per_edge: the initial samples of each edge. None where f vanishes or is not
    finite on the polygon, or the winding does not settle within max_rounds refinements (a zero
    on or next to an edge), or is not an integer."""
    corners = np.asarray(corners, dtype=complex)
    ends = np.append(corners, corners[0])
    n_edges = corners.size
    counts = np.broadcast_to(np.asarray(samples_per_edge, dtype=int), (n_edges,))
    s = np.concatenate([k + np.arange(n) / n for k, n in enumerate(counts)] + [[float(n_edges)]])

    def point(x):
        k = np.minimum(np.floor(x).astype(int), n_edges - 1)
        return ends[k] + (x - k) * (ends[k + 1] - ends[k])

    values = f(point(s))
    for _ in range(max_rounds):
        if not np.all(np.isfinite(values)) or np.any(values == 0):
            return None
        mid = 0.5 * (s[:-1] + s[1:])
        at_mid = f(point(mid))
        if not np.all(np.isfinite(at_mid)):
            return None
        turn = np.angle(values[1:] / values[:-1])
        first, second = np.angle(at_mid / values[:-1]), np.angle(values[1:] / at_mid)
        bad = (np.abs(first) > max_turn) | (np.abs(second) > max_turn) | (np.abs(first + second - turn) > 1e-9)
        if not bad.any():
            winding = turn.sum() / (2 * np.pi)
            count = round(winding)
            return int(count) if abs(winding - count) < 1e-6 and count >= 0 else None
        order = np.argsort(np.concatenate([s, mid[bad]]), kind="stable")
        s = np.concatenate([s, mid[bad]])[order]
        values = np.concatenate([values, at_mid[bad]])[order]
    return None
