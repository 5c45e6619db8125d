"""Bracketing sign changes of a sampled scalar function (generic, no physics)."""

from __future__ import annotations

import numpy as np


def sign_change_brackets(x, g, zero_tol=0.0):
    """Intervals (x_i, x_{i+1}) of the grid x over which the samples g change sign; |g| <
    zero_tol counts as zero (no sign)."""
    s = np.where(np.abs(g) < zero_tol, 0.0, np.sign(g))
    return [(x[i], x[i + 1]) for i in range(len(x) - 1) if s[i] * s[i + 1] < 0]


def brentq(f, lo, hi, **options):
    """scipy.optimize.brentq, imported on first use: scipy.optimize takes about 0.6 s to import,
    which every command would pay at start-up."""
    from scipy.optimize import brentq as scipy_brentq

    return scipy_brentq(f, lo, hi, **options)
