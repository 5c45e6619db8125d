"""Bracketing sign changes of a sampled scalar function (generic, no physics)."""

from __future__ import annotations

import numpy as np

_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def golden_flip(f, lo, hi, sign, max_iter=20):
    """Search (lo, hi) for x where sign * f(x) < 0, by golden-section on -sign * f; None if
    no such x is found."""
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


def sign_change_brackets(x, g, f, zero_tol=0.0):
    """Intervals of x with one sign change of g = f(x) sampled on the grid x: the grid's sign
    changes, plus a pair around each grid extremum nearer to zero than g varies over one grid
    step, where a golden-section search on f finds the other sign (a root pair between grid
    points). |g| < zero_tol counts as zero (no sign)."""
    s = np.where(np.abs(g) < zero_tol, 0.0, np.sign(g))
    out = [(x[i], x[i + 1]) for i in range(len(x) - 1) if s[i] * s[i + 1] < 0]
    for i in range(1, len(x) - 1):
        if s[i] == 0 or not (s[i - 1] == s[i] == s[i + 1]):
            continue
        if not (s[i] * g[i] <= s[i] * g[i - 1] and s[i] * g[i] <= s[i] * g[i + 1]):
            continue  # not the grid point closest to zero among its neighbours
        if abs(g[i]) > max(abs(g[i + 1] - g[i]), abs(g[i - 1] - g[i])):
            continue  # zero is further away than g varies over one grid step
        flip = golden_flip(f, x[i - 1], x[i + 1], s[i])
        if flip is not None:
            out += [(x[i - 1], flip), (flip, x[i + 1])]
    return sorted(out)
