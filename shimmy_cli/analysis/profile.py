"""Profile-likelihood intervals for a least-squares fit (`analysis.fit`), where the linearised
one is unreliable.

For weighted residuals r(x), χ²(x) = |r(x)|². The linearised 95 % interval of parameter j is
est ± 1.96 se_j; along the direction that the linear model says minimises χ² at fixed x_j,
x = est ± 1.96 cov[:, j] / se_j, it predicts Δχ² = 1.96² s² (s² the residual variance scale:
1 for known standard deviations). Where the actual Δχ² at either end differs from that by more
than LINEARITY_TOL relative, the interval is taken from the profile instead: the x_j on each
side where min over the other parameters of χ² rises by 1.96² s² above the minimum.
"""

from __future__ import annotations

import numpy as np

from .sensitivity import jac_option, restrict

Z95_SQUARED = 1.959964**2
LINEARITY_TOL = 0.25  # relative misfit of the linear model's Δχ² at the interval's ends that calls for the profile
MAX_WIDENING = 4  # the search for a profile end doubles its step at most this many times
PROFILE_EVALUATIONS = 8  # residual evaluations of the inner least squares at one profile point
END_TOL = 0.02  # an end of the interval to this share of the standard error


def _chi2(f, x) -> float:
    r = f(x)
    return float(r @ r)


def linear_is_reliable(f, x_best, j, cov, s2, chi2_min) -> bool:
    """Whether the linearised interval of parameter j holds: χ² at its two ends along the
    linear model's profile direction rises by 1.96² s² within LINEARITY_TOL."""
    se = np.sqrt(cov[j, j])
    target = Z95_SQUARED * s2
    for sign in (-1.0, 1.0):
        x = x_best + sign * Z95_SQUARED**0.5 * cov[:, j] / se
        rise = _chi2(f, x) - chi2_min
        if not abs(rise - target) <= LINEARITY_TOL * target:
            return False
    return True


def profile(f, x_best, j, value, others_start, lower, upper, scale):
    """min over the other parameters of χ² with parameter j at `value` (a few trust-region
    steps, PROFILE_EVALUATIONS residual evaluations at most), and the minimiser of the others
    (started from others_start)."""
    from scipy.optimize import least_squares

    others = np.array([k for k in range(x_best.size) if k != j], dtype=int)

    x_fixed = x_best.copy()
    x_fixed[j] = value
    g = restrict(f, x_fixed, others)

    if not others.size:
        return _chi2(g, np.zeros(0)), others_start
    y0 = np.clip(others_start, lower[others] + 1e-12 * scale[others], upper[others] - 1e-12 * scale[others])
    r = least_squares(
        g,
        y0,
        bounds=(lower[others], upper[others]),
        x_scale=scale[others],
        jac=jac_option(g),
        diff_step=1e-5,
        method="trf",
        max_nfev=PROFILE_EVALUATIONS,
    )
    return float(2 * r.cost), r.x


def profile_interval(f, x_best, j, se, s2, chi2_min, lower, upper, scale, cov=None):
    """(low, high, reaches_bound) of the 95 % profile-likelihood interval of parameter j: on each
    side the x_j where the profile's χ² rises by 1.96² s² (Brent between the estimate and a
    step from 1.96 se doubled until the rise is reached, or the bound: then the bound; the other
    parameters started where the linear model puts them, from `cov`, where given). None
    where the profile does not rise from the estimate (the minimum was not one: the fit's
    numerical noise, or a better minimum nearby)."""
    from scipy.optimize import brentq

    target = Z95_SQUARED * s2
    others = np.array([k for k in range(x_best.size) if k != j], dtype=int)
    ends, at_bound = [], False
    for sign, limit in ((-1.0, lower[j]), (1.0, upper[j])):
        last, seen = {"others": x_best[others].copy()}, {}

        def rise(value, last=last, seen=seen):
            """The profile's rise above the target at x_j = value, each value solved once
            (Brent evaluates its bracket's ends again)."""
            if value not in seen:
                start = last["others"]
                if cov is not None:  # the linear model's conditional optimum of the others at x_j = value
                    start = x_best[others] + cov[others, j] / cov[j, j] * (value - x_best[j])
                chi2, last["others"] = profile(f, x_best, j, value, start, lower, upper, scale)
                seen[value] = chi2 - chi2_min - target
            return seen[value]

        step, near = 1.96 * se, x_best[j]
        far = min(max(near + sign * step, lower[j]), upper[j])
        above = rise(far) >= 0
        for _ in range(MAX_WIDENING):
            if above or far == limit:
                break
            step *= 2
            near, far = far, min(max(far + sign * step, lower[j]), upper[j])
            above = rise(far) >= 0
        if not above:  # the bound (or the widening's end) before the rise: the interval ends there
            ends.append(far)
            at_bound = True
            continue
        try:
            ends.append(brentq(rise, near, far, xtol=END_TOL * se, rtol=1e-8))
        except ValueError:  # no rise from the estimate: it was no minimum of the profile
            return None
    return ends[0], ends[1], at_bound
