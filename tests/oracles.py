"""Oracles independent of the code under test: counting roots of the closed-form D(λ) by the
argument principle (no discretisation, no root-finding of the product involved)."""

from __future__ import annotations

import sys
from pathlib import Path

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


def closed_form_D(p, lam, towing_speed, caster_length):
    """D(λ) written out again from docs/theory.md (no series branch: keep λ away from 0):
    J_A λ² + b_t λ + k I2 - k (a - l) [(a - l) L g1(z) - L² g2(z)], z = λ L / V, L = 2a."""
    a, l, L = p.a, caster_length, 2.0 * p.a
    z = np.asarray(lam, dtype=complex) * L / towing_speed
    e = np.exp(-z)
    g1, g2 = (1.0 - e) / z, (1.0 - e * (1.0 + z)) / z**2
    J = p.J_C + p.mass * (p.lC_over_l * l) ** 2
    I2 = 2 * a * l**2 + 2 * a**3 / 3
    return J * lam**2 + p.b_t * lam + p.k * I2 - p.k * (a - l) * ((a - l) * L * g1 - L**2 * g2)


def count_unstable_roots(p, towing_speed, caster_length, radius=120.0, n=3_000):
    """Number of roots of D with 0 < Re λ < radius and |Im λ| < radius (winding number of the
    closed-form D around that square; n (even) samples per edge, none at λ = 0)."""
    s = (np.arange(n) + 0.5) / n
    bl, br, tr, tl = complex(0, -radius), complex(radius, -radius), complex(radius, radius), complex(0, radius)
    z = np.concatenate([bl + (br - bl) * s, br + (tr - br) * s, tr + (tl - tr) * s, tl + (bl - tl) * s, [bl + (br - bl) * s[0]]])
    d = closed_form_D(p, z, towing_speed, caster_length)
    return int(round(np.sum(np.angle(d[1:] / d[:-1])) / (2 * np.pi)))


def axis_crossings(p, caster_length, v_min, v_max, dv=1e-3):
    """(V, ω, unstable roots below, above) of every crossing of the imaginary axis by a root of
    D as V grows at fixed l: the winding-number count on a dense scan over V, each change of
    it solved by Newton on D(iω; V) = 0 (scipy) from the bracket's middle and the ω where |D|
    is least on the axis there. Independent of the product's phase scans and curves."""
    from scipy.optimize import fsolve

    speeds = np.arange(v_min, v_max + dv / 2, dv)
    counts = [count_unstable_roots(p, V, caster_length) for V in speeds]
    out = []
    w = np.linspace(0.1, 120.0, 24_000)
    for i in np.flatnonzero(np.diff(counts)):
        V0 = 0.5 * (speeds[i] + speeds[i + 1])
        w0 = w[np.argmin(np.abs(closed_form_D(p, 1j * w, V0, caster_length)))]

        def F(x):
            d = closed_form_D(p, 1j * x[1], x[0], caster_length)
            return [d.real, d.imag]

        x, _, ok, _ = fsolve(F, [V0, w0], full_output=True, xtol=1e-13)
        if ok == 1 and all(abs(x[0] - o[0]) > 1e-9 * x[0] for o in out):  # a miscount near a crossing: once
            out.append((float(x[0]), float(x[1]), counts[i], counts[i + 1]))
    return out


def exact_rightmost_root(p, towing_speed, caster_length, N=60):
    """The rightmost root of D (Im ≥ 0) [1/s]: located by Chebyshev collocation of the DDE's
    infinitesimal generator (benchmarks/spectral_reference.py, no code shared with shimmy's
    semi-discretisation or root counting), then Newton on the closed-form D from each of the
    generator's six rightmost eigenvalues; the rightmost root reached."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from spectral_reference import generator

    lam = np.linalg.eigvals(generator(p, towing_speed, caster_length, N))
    best = None
    for z in lam[np.argsort(-lam.real)][:6]:
        z = complex(z.real, abs(z.imag))
        for _ in range(60):
            h = 1e-7 * max(1.0, abs(z))
            D = lambda lam: closed_form_D(p, lam, towing_speed, caster_length)  # noqa: E731
            step = D(z) / ((D(z + h) - D(z - h)) / (2 * h))
            z -= step
            if abs(step) < 1e-13 * max(1.0, abs(z)):
                break
        else:
            continue
        if best is None or z.real > best.real:
            best = complex(z)
    return best
