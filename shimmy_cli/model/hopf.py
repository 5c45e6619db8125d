"""Non-smooth Hopf bifurcation of rectilinear rolling: the coefficient δ by first-harmonic balance.

Near a Hopf point (V_cr, ω) the amplitude r of ψ follows the non-smooth normal form
ṙ = μ(V) r + δ r² (seed eq. 47-48): the sliding zone at the rear edge is O(r) wide, so the
sliding correction to the torque is O(r²). Put the critical mode ψ = r cos ωt into the
nonlinear contact model, take the first harmonic ΔM̂ of the torque minus its linear part, and
balance it against the characteristic function: D(iω + Δλ) r = ΔM̂ gives Δλ = ΔM̂ / (r D_λ), so

    δ = Re(ΔM̂ / (r² D_λ))   [1/(s rad)].

δ > 0: subcritical (unstable cycles on the stable side, bistability); δ < 0: supercritical.
Cycles are born on the cone r0 = -μ'(V_cr) (V - V_cr) / δ.
"""

from __future__ import annotations

import numpy as np

from .contact import periodic_integrals
from .interface import has_capability
from .linear import characteristic_derivatives, speed_sensitivity


def harmonic_mesh(p, towing_speed, omega, tips_per_patch=200, min_points=128):
    """Mesh points per period: at least min_points and tips_per_patch tips in the patch, an
    even number (ψ = r cos ωt is then odd over half a period on the mesh)."""
    period = 2 * np.pi / omega
    n = int(max(min_points, np.ceil(tips_per_patch * towing_speed * period / (2 * p.a))))
    return n + n % 2


def torque_first_harmonic(p, towing_speed, caster_length, omega, amplitude, n=None, sliding=True):
    """First harmonic M̂ = (2/T) ∫ M(t) e^{-iωt} dt of the contact torque for ψ = r cos ωt.
    On an even mesh the second half period is the mirror image of the first (ψ set to exactly
    minus the first half's values): the contact is computed over half a period."""
    n = n or harmonic_mesh(p, towing_speed, omega)
    period = 2 * np.pi / omega
    t = np.arange(n) * period / n
    psi = amplitude * np.cos(omega * t)
    odd = n % 2 == 0
    if odd:
        psi[n // 2 :] = -psi[: n // 2]
    torque, _ = periodic_integrals(p, towing_speed, caster_length, psi, period, sliding, odd=odd)
    return 2.0 / n * np.sum(torque * np.exp(-1j * omega * t))


def criticality(delta: float, neutral_tol: float) -> str:
    """'sub' (δ > 0), 'super' (δ < 0), 'neutral' (|δ| ≤ neutral_tol [1/(s rad)]) or 'unknown'
    (δ nan: a model without a sliding contact, `has_capability`)."""
    if np.isnan(delta):
        return "unknown"
    if abs(delta) <= neutral_tol:
        return "neutral"
    return "sub" if delta > 0 else "super"


def hopf_coefficient(p, towing_speed, caster_length, omega, amplitude=1e-4, n=None, tips_per_patch=200):
    """δ [1/(s rad)] at the Hopf point (V_cr, ω) from an evaluation amplitude r [rad].

    ΔM̂ is the model's first harmonic of the torque beyond its linear part (`harmonic_excess`;
    for the brush the torque harmonic with sliding minus the same without sliding, on the same
    mesh: the O(r²) sliding correction is far smaller than the O(r) torque, and this difference
    cancels the discretisation error of the O(r) part).
    """
    delta_m = p.harmonic_excess(towing_speed, caster_length, omega, amplitude, tips_per_patch=tips_per_patch, n=n)
    d_lam, _ = characteristic_derivatives(p, 1j * omega, towing_speed, caster_length)
    return float((delta_m / (amplitude**2 * complex(d_lam))).real)


def hopf_quantities(p, towing_speed, caster_length, omega, amplitude=1e-4, tips_per_patch=200):
    """(μ'(V_cr) = d Re λ/dV [1/m], δ [1/(s rad)], cone slope -μ'/δ [rad per m/s]) at a Hopf point;
    δ and the slope nan for a model without a sliding contact (its criticality 'unknown')."""
    V, l = towing_speed, caster_length
    dmu = float(speed_sensitivity(p, 1j * omega, V, l).real)
    if not has_capability(p, "hopf_coefficient"):
        return dmu, np.nan, np.nan
    delta = hopf_coefficient(p, V, l, omega, amplitude=amplitude, tips_per_patch=tips_per_patch)
    return dmu, delta, (-dmu / delta if delta != 0 else np.nan)
