"""Oracles independent of the code under test: counting roots of the closed-form D(λ) by the
argument principle (no discretisation, no root-finding of the product involved)."""

from __future__ import annotations

import numpy as np

from shimmy_cli.model.linear import characteristic_function


def count_roots_right_of(p, towing_speed, caster_length, re_min=0.05, radius=400.0, n=200_000):
    """Number of roots of D with re_min < Re λ < radius and |Im λ| < radius (winding number)."""
    s = np.linspace(0.0, 1.0, n, endpoint=False)
    # Counter-clockwise rectangle: bottom-left -> bottom-right -> top-right -> top-left -> back.
    bl, br, tr, tl = complex(re_min, -radius), complex(radius, -radius), complex(radius, radius), complex(re_min, radius)
    edges = [bl + (br - bl) * s, br + (tr - br) * s, tr + (tl - tr) * s, tl + (bl - tl) * s]
    z = np.concatenate(edges + [edges[0][:1]])
    d = characteristic_function(p, z, towing_speed, caster_length)
    winding = np.sum(np.angle(d[1:] / d[:-1])) / (2 * np.pi)
    return int(round(winding))


def fit_mode(t, psi):
    """λ = σ + iω of a signal dominated by one damped/growing oscillation, by linear
    prediction: ψ_{n+1} = α ψ_n - β ψ_{n-1} holds exactly for Re(c z^n), z = e^{λ dt}."""
    dt = t[1] - t[0]
    A = np.column_stack([psi[1:-1], -psi[:-2]])
    alpha, beta = np.linalg.lstsq(A, psi[2:], rcond=None)[0]
    z = complex(alpha / 2, np.sqrt(max(beta - alpha**2 / 4, 0.0)))
    lam = np.log(z) / dt
    return complex(lam.real, abs(lam.imag))
