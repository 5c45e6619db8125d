"""Linearised caster dynamics: the distributed-delay DDE and its exact characteristic function.

Around rectilinear rolling (ψ ≡ 0) sliding drops out and the contact deformation is
q(x, t) = (l - x) ψ(t) + (a - l) ψ(t - (a - x)/V), so (see docs/theory.md)

    J_A ψ'' + b_t ψ' = -k I2 ψ(t) + ∫_0^{2a/V} w(θ) ψ(t - θ) dθ,
    I2 = 2 a l² + 2 a³ / 3,   w(θ) = k (a - l) V (a - l - V θ).

Its characteristic function, with z = λ L / V and L = 2a, is

    D(λ) = J_A λ² + b_t λ + k I2 - k (a - l) [(a - l) L g1(z) - L² g2(z)],
    g1(z) = (1 - e^{-z}) / z,   g2(z) = (1 - e^{-z} (1 + z)) / z².

Units: V [m/s], l [m], λ [1/s], ω [rad/s].
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

from ..numerics.newton import solve_complex
from ..numerics.roots import bracketed_roots, brentq, sign_changes
from ..numerics.semidiscretisation import (
    ReducedCharacteristic,
    dominant_root,
    one_step_map,
    one_step_maps,
    reduced_characteristics,
    rightmost_exponent,
)
from .parameters import ModelParameters

_SERIES_BELOW = 1e-4  # |z| below which g1, g2 and their derivatives use Taylor series


def _g(z):
    """g1, g2 and their derivatives g1', g2' for complex z (array-friendly; one z by cmath, as
    the curve tracers and root finders call it point by point, where numpy's per-call overhead
    would be most of the cost)."""
    if np.ndim(z) == 0:
        z = complex(z)
        return _g_series(z) if abs(z) < _SERIES_BELOW else _g_closed(z, cmath.exp(-z))
    z = np.asarray(z, dtype=complex)
    small = np.abs(z) < _SERIES_BELOW
    if not small.any():
        return _g_closed(z, np.exp(-z))
    zs = np.where(small, 1.0, z)  # avoid 0/0 on the series branch
    out = [np.asarray(v) for v in _g_closed(zs, np.exp(-zs))]
    for v, series in zip(out, _g_series(z[small]), strict=True):
        v[small] = series
    return tuple(out)


def _g_series(z):
    """(g1, g2, g1', g2') by their Taylor series at 0 (for |z| < _SERIES_BELOW)."""
    return (
        1 - z / 2 + z**2 / 6 - z**3 / 24,
        0.5 - z / 3 + z**2 / 8 - z**3 / 30,
        -0.5 + z / 3 - z**2 / 8,
        -1 / 3 + z / 4 - z**2 / 10,
    )


def _g_closed(z, e):
    """(g1, g2, g1', g2') in closed form, e = exp(-z) (z ≠ 0)."""
    num2 = 1.0 - e * (1.0 + z)
    return (1.0 - e) / z, num2 / z**2, (z * e - (1.0 - e)) / z**2, (z**2 * e - 2.0 * num2) / z**3


def second_moment(p: ModelParameters, caster_length):
    """I2 = ∫_{-a}^{a} (x - l)² dx [m^3]."""
    return 2.0 * p.a * caster_length**2 + 2.0 * p.a**3 / 3.0


@dataclass(frozen=True)
class LinearDDE:
    """ψ'' = -damping ψ' - stiffness ψ + ∫_0^delay (w0 + w1 θ) ψ(t - θ) dθ (per unit J_A)."""

    damping: float  # b_t / J_A [1/s]
    stiffness: float  # k I2 / J_A [1/s²]
    delay: float  # 2a / V [s]
    w0: float  # kernel at θ = 0 [1/s³]
    w1: float  # kernel slope [1/s⁴]

    def kernel(self, theta):
        return self.w0 + self.w1 * np.asarray(theta)


def linear_dde(p: ModelParameters, towing_speed: float, caster_length: float) -> LinearDDE:
    """Coefficients of the linearised equation of motion at (V, l), divided by J_A."""
    V, l = towing_speed, caster_length
    J = p.inertia(l)
    gain = p.k * (p.a - l) * V / J
    return LinearDDE(
        damping=p.b_t / J,
        stiffness=p.k * second_moment(p, l) / J,
        delay=2.0 * p.a / V,
        w0=gain * (p.a - l),
        w1=-gain * V,
    )


def characteristic_function(p: ModelParameters, lam, towing_speed, caster_length):
    """D(λ) [N m]: the rectilinear motion has a mode e^{λt} where D(λ) = 0."""
    V, l, L = towing_speed, caster_length, 2.0 * p.a
    lam = np.asarray(lam, dtype=complex)
    g1, g2, _, _ = _g(lam * L / V)
    delayed = (p.a - l) * L * g1 - L**2 * g2
    return p.inertia(l) * lam**2 + p.b_t * lam + p.k * second_moment(p, l) - p.k * (p.a - l) * delayed


def characteristic_derivatives(p: ModelParameters, lam, towing_speed, caster_length):
    """(∂D/∂λ [N m s], ∂D/∂V [N s]) at fixed l."""
    V, l, L = towing_speed, caster_length, 2.0 * p.a
    lam = np.asarray(lam, dtype=complex)
    z = lam * L / V
    _, _, dg1, dg2 = _g(z)
    d_delayed_dz = (p.a - l) * L * dg1 - L**2 * dg2
    dD_dz = -p.k * (p.a - l) * d_delayed_dz
    dD_dlam = 2.0 * p.inertia(l) * lam + p.b_t + dD_dz * L / V
    dD_dV = dD_dz * (-z / V)
    return dD_dlam, dD_dV


def speed_sensitivity(p: ModelParameters, lam, towing_speed, caster_length):
    """dλ/dV [1/m] of a root λ of D, by implicit differentiation."""
    dD_dlam, dD_dV = characteristic_derivatives(p, lam, towing_speed, caster_length)
    return -dD_dV / dD_dlam


def polish_roots(p: ModelParameters, lam0, towing_speed, caster_length, tol=1e-12, max_iter=50) -> np.ndarray:
    """Newton's method λ ← λ - D/D_λ for D(λ) = 0 from every start in lam0 at once; each root,
    nan where Newton does not settle (step below tol · max(1, |λ|)) within max_iter steps."""
    lam = np.array(lam0, dtype=complex).ravel()
    out = np.full(lam.shape, np.nan + 0j)
    live = np.arange(lam.size)
    with np.errstate(all="ignore"):  # far-left starts overflow e^{-z}: those fail, as they should
        for _ in range(max_iter):
            d_lam, _ = characteristic_derivatives(p, lam, towing_speed, caster_length)
            step = -characteristic_function(p, lam, towing_speed, caster_length) / d_lam
            lam = lam + step
            ok = np.isfinite(lam)
            done = ok & (np.abs(step) < tol * np.maximum(1.0, np.abs(lam)))
            out[live[done]] = lam[done]
            keep = ok & ~done
            lam, live = lam[keep], live[keep]
            if not live.size:
                break
    return out


def characteristic_roots(p, towing_speed, caster_length, re_range=(-30.0, 10.0), im_max=200.0, n_starts=(9, 41)):
    """Roots of D with Im λ ≥ 0 found by Newton from a grid of starts in the given box.

    Independent of any discretisation: meant as an oracle. Sorted by decreasing Re λ.
    """
    re, im = np.meshgrid(np.linspace(*re_range, n_starts[0]), np.linspace(0.0, im_max, n_starts[1]), indexing="ij")
    found = polish_roots(p, re + 1j * im, towing_speed, caster_length)
    roots: list[complex] = []
    for lam in found:
        if not np.isfinite(lam) or lam.imag < -1e-9 or not (re_range[0] - 5 <= lam.real <= re_range[1] + 5):
            continue
        lam = complex(lam.real, abs(lam.imag))
        if all(abs(lam - r) > 1e-6 * max(1.0, abs(lam)) for r in roots):
            roots.append(lam)
    return sorted(roots, key=lambda r: -r.real)


def polish_boundary(p: ModelParameters, towing_speed, omega, caster_length):
    """Newton on D(iω; V) = 0 in the unknowns (V, ω) at fixed l. Returns (V, ω) or None."""

    def residual(x):
        return characteristic_function(p, 1j * x[1], x[0], caster_length)

    def jacobian(x):
        dd_dlam, dd_dV = characteristic_derivatives(p, 1j * x[1], x[0], caster_length)
        return dd_dV, 1j * dd_dlam

    return solve_complex(residual, (towing_speed, omega), jacobian)


def imaginary_axis_residual(p: ModelParameters, phi, caster_length):
    """On the imaginary axis λ = iω, D depends on ω and on the delay phase φ = ω 2a/V only.

    Returns (ω(φ), R(φ)): D(iω; V = 2aω/φ) = 0 exactly where R = 0 (and ω > 0). With joint
    damping (b_t > 0) Im D = 0 fixes ω = Im(bracket)/b_t and R = Re D / (k I2); without, Re D = 0
    fixes ω² and R = Im D / (k (a - l) L²), the factor a - l divided out (at l = a every V is
    neutral: D = J λ² + k I2). ω is nan where ω² < 0.
    """
    # one (φ, l) in Python scalars: the curve tracers and root finders call it point by point,
    # and numpy's 0-d arithmetic cost ten times the work
    scalar = np.ndim(phi) == 0 and np.ndim(caster_length) == 0
    l, L = (float(caster_length) if scalar else caster_length), 2.0 * p.a
    g1, g2, _, _ = _g(1j * float(phi) if scalar else 1j * np.asarray(phi))
    delayed = (p.a - l) * L * g1 - L**2 * g2
    bracket = p.k * (p.a - l) * delayed
    J = p.inertia(l)
    stiffness = p.k * second_moment(p, l)
    if p.b_t > 0:
        omega = bracket.imag / p.b_t
        return omega, (-J * omega**2 + stiffness - bracket.real) / stiffness
    omega2 = (stiffness - bracket.real) / J
    if scalar:
        omega = math.sqrt(omega2) if omega2 >= 0 else math.nan
    else:
        omega = np.where(omega2 >= 0, np.sqrt(np.abs(omega2)), np.nan)
    return omega, delayed.imag / L**2


def frequency_bound(p: ModelParameters, caster_length) -> float:
    """An upper bound [rad/s] on the frequency ω of any root of D on the imaginary axis."""
    l, L = caster_length, 2.0 * p.a
    bound = p.k * (second_moment(p, l) + abs(p.a - l) * (abs(p.a - l) * L + L**2 / 2))
    return float(np.sqrt(bound / p.inertia(l)) + (p.b_t / p.inertia(l) if p.b_t > 0 else 0.0) + 1.0)


def exact_boundaries(p: ModelParameters, caster_length, v_min, v_max, phi_step=2e-3):
    """All (V, ω) with D(iω; V) = 0, v_min ≤ V ≤ v_max, ω > 0, at one caster length.

    Scans the phase φ = 2aω/V, brackets sign changes of the residual and refines them all at
    once (`roots.bracketed_roots`, to 1e-14). Sorted by V. Does not use any discretisation: an oracle for the chart.
    """
    l, L = caster_length, 2.0 * p.a
    phi_max = frequency_bound(p, l) * L / v_min
    if abs(p.a - l) < 1e-15:
        return []
    phi = np.arange(phi_step, phi_max + phi_step, phi_step)
    _, res = imaginary_axis_residual(p, phi, l)
    i = sign_changes(res)
    roots = bracketed_roots(lambda f, _: imaginary_axis_residual(p, f, l)[1], phi[i], phi[i + 1], xtol=1e-14, rtol=1e-14)
    out = []
    for root in roots[np.isfinite(roots)]:
        omega = float(imaginary_axis_residual(p, root, l)[0])
        if not omega > 0:
            continue
        V = omega * L / root
        if v_min <= V <= v_max:
            out.append((float(V), omega))
    return sorted(out)


def _pair_count_changes(p: ModelParameters, caster_length, v_min, v_max):
    """(unstable root pairs of D at v_min, [(V, ±1) at every exact boundary crossing above it,
    by the sign of d Re λ / dV there])."""
    l = caster_length
    start = sum(1 for r in characteristic_roots(p, v_min, l) if r.real > 0)
    crossings = exact_boundaries(p, l, v_min, v_max) if v_max > v_min else []
    return start, [(V, int(np.sign(speed_sensitivity(p, 1j * omega, V, l).real))) for V, omega in crossings]


def unstable_pair_counts(p: ModelParameters, caster_length, speeds) -> np.ndarray:
    """Number of roots of D with Re λ > 0 and Im λ ≥ 0 (pairs) at each towing speed [m/s]:
    counted at the lowest speed by `characteristic_roots`, then changed by ±1 at every exact
    boundary crossing above it. 0 = rectilinear motion stable."""
    speeds = np.asarray(speeds, dtype=float)
    start, changes = _pair_count_changes(p, caster_length, float(speeds.min()), float(speeds.max()))
    counts = np.full(speeds.shape, start)
    for V, change in changes:
        counts[speeds > V] += change
    return counts


def onset_speed(p: ModelParameters, caster_length, v_min, v_max) -> float:
    """The lowest speed in [v_min, v_max] at which the rectilinear motion loses stability as V
    increases [m/s]; nan if it is already unstable at v_min or never loses it."""
    count, changes = _pair_count_changes(p, caster_length, v_min, v_max)
    if count:
        return float("nan")
    for V, change in changes:
        count += change
        if count > 0:
            return float(V)
    return float("nan")


def reference_frequency(p: ModelParameters, caster_length):
    """√(k I2 / J_A) [rad/s]: the undelayed natural frequency, used to size time steps."""
    return np.sqrt(p.k * second_moment(p, caster_length) / p.inertia(caster_length))


def semi_discretisation_steps(p: ModelParameters, towing_speed, caster_length, steps_per_period, min_steps_per_delay):
    """Steps r per delay 2a/V: at least min_steps_per_delay, and steps_per_period per
    reference period 2π/ω_ref (a long delay at low speed needs many steps)."""
    delay = 2.0 * p.a / np.asarray(towing_speed, dtype=float)
    per_period = np.ceil(delay * reference_frequency(p, caster_length) * steps_per_period / (2 * np.pi))
    return np.maximum(min_steps_per_delay, per_period).astype(int)


def _state_space(p: ModelParameters, towing_speed, caster_length):
    """(A, b, c, kernel, delay) of y = (ψ, Ω): y' = A y + b ∫ w(θ) c·y(t - θ) dθ, the kernel
    w = w0 + w1 θ as its coefficients (w0, w1) (closed-form hat weights)."""
    m = linear_dde(p, towing_speed, caster_length)
    A = np.array([[0.0, 1.0], [-m.stiffness, -m.damping]])
    return A, (0.0, 1.0), (1.0, 0.0), (m.w0, m.w1), m.delay


def semi_discretised_map(p: ModelParameters, towing_speed, caster_length, steps: int):
    """(Φ, h): one-step map of the semi-discretised linear DDE on (ψ, Ω, ψ-history), step h [s]."""
    system = _state_space(p, towing_speed, caster_length)
    return one_step_map(*system, steps), system[-1] / steps


def semi_discretised_maps(p: ModelParameters, towing_speed, caster_lengths, steps: int) -> np.ndarray:
    """The one-step maps Φ at one V and several l (equal r steps per delay), stacked: each equal
    to `semi_discretised_map`'s (one batched build)."""
    systems = [_state_space(p, towing_speed, l) for l in caster_lengths]
    _, b, c, _, delay = systems[0]
    return one_step_maps(np.stack([sy[0] for sy in systems]), b, c, [sy[3] for sy in systems], delay, steps)


def semi_discretised_boundary(p: ModelParameters, towing_speed, omega, caster_length, steps: int, max_iter=40):
    """(V, ω) where the semi-discretised map (r = steps per delay) has an eigenvalue e^{iωh}.

    Newton from (towing_speed, omega) on the map's O(r) characteristic value f(V, ω): ∂f/∂ω
    analytic (dc/dz · i h z); ∂f/∂V by a forward difference at the start, then updated from
    each step (the secant in V, the step's ω-part taken out with the mean ∂f/∂ω of its ends),
    so that one reduced characteristic is built per iterate. Converged when a step is below
    1e-12 relative; None if it fails or leaves V, ω > 0.
    """

    def at(V, w):
        chi = ReducedCharacteristic(*_state_space(p, V, caster_length), steps)
        h = _step(p, V, steps)
        z = np.exp(1j * w * h)
        f, df = chi.value(z, derivative=True)
        return complex(f), complex(df * 1j * h * z)

    V, w = float(towing_speed), float(omega)
    f, f_w = at(V, w)
    dV = 1e-7 * V
    f_V = (at(V + dV, w)[0] - f) / dV
    for _ in range(max_iter):
        J = np.array([[f_V.real, f_w.real], [f_V.imag, f_w.imag]])
        try:
            dx = np.linalg.solve(J, [-f.real, -f.imag])
        except np.linalg.LinAlgError:
            return None
        V_new, w_new = V + dx[0], w + dx[1]
        if not (np.isfinite(V_new) and np.isfinite(w_new) and V_new > 0 and w_new > 0):
            return None
        if np.max(np.abs(dx)) < 1e-12 * max(1.0, abs(V_new), abs(w_new)):
            return float(V_new), float(w_new)
        f_new, f_w_new = at(V_new, w_new)
        if dx[0] != 0:
            f_V = (f_new - f - 0.5 * (f_w + f_w_new) * dx[1]) / dx[0]
        V, w, f, f_w = V_new, w_new, f_new, f_w_new
    return None


LEADING_SEEDS = 4  # leading roots followed from one caster length to the next by the fast chart


def _step(p: ModelParameters, towing_speed, steps) -> float:
    """The semi-discretisation step h = (2a/V) / r [s]."""
    return 2.0 * p.a / towing_speed / steps


def _exponent(z: complex, h: float) -> complex:
    """λ = ln z / h with Im λ ≥ 0 [1/s], for an eigenvalue z of the one-step map."""
    return complex(np.log(abs(z)) / h, abs(np.angle(z)) / h)


def _fast_dominant(p: ModelParameters, towing_speed, caster_length, steps: int, seeds):
    """(dominant eigenvalue z or None, the roots found) of the map by the verified Newton
    (`semidiscretisation.dominant_root`) from the exponents `seeds` [1/s]."""
    chi = ReducedCharacteristic(*_state_space(p, towing_speed, caster_length), int(steps))
    return dominant_root(chi, np.exp(np.atleast_1d(seeds) * _step(p, towing_speed, steps)))


def spectral_data(p: ModelParameters, towing_speed: float, caster_lengths, steps, method: str = "dense") -> np.ndarray:
    """Rows (spectral radius, growth rate [1/s], frequency [rad/s]) of the semi-discretised map
    at one V and many l (steps: r per delay for each l).

    dense: the eigenvalues of every map (maps with equal step counts stacked so that LAPACK sees
    them in one call). fast: the dominant eigenvalue by Newton on the O(r) characteristic
    function from the previous caster length's leading roots, verified by the argument
    principle (`semidiscretisation.dominant_root`); the dense eigenvalues where that fails (the
    first l).
    """
    caster_lengths, steps = np.asarray(caster_lengths, float), np.asarray(steps, int)
    out = np.empty((caster_lengths.size, 3))
    if method == "fast":
        systems = [_state_space(p, towing_speed, l) for l in caster_lengths]
        _, b, c, _, delay = systems[0]
        chis = reduced_characteristics(np.stack([sy[0] for sy in systems]), b, c, [sy[3] for sy in systems], delay, steps)
        seeds = None  # leading exponents λ [1/s] at the previous caster length
        for i, chi in enumerate(chis):
            z = None
            if seeds is not None:
                z, roots = dominant_root(chi, np.exp(seeds * chi.h))
            if z is None:
                zs = np.linalg.eigvals(semi_discretised_map(p, towing_speed, caster_lengths[i], int(steps[i]))[0])
                lead = zs[np.argsort(-np.abs(zs))]
                z, roots = lead[0], [w for w in lead[: LEADING_SEEDS * 2] if w.imag >= 0][:LEADING_SEEDS]
            seeds = np.log(np.array(roots)) / chi.h
            lam = _exponent(z, chi.h)
            out[i] = abs(z), lam.real, lam.imag
        return out
    for r in np.unique(steps):
        idx = np.flatnonzero(steps == r)
        maps = semi_discretised_maps(p, towing_speed, caster_lengths[idx], int(r))
        radius, lam = rightmost_exponent(maps, _step(p, towing_speed, r))
        out[idx, 0], out[idx, 1], out[idx, 2] = radius, lam.real, lam.imag
    return out


def growth_rate(p: ModelParameters, towing_speed: float, caster_length: float, steps: int, guess=None):
    """Rightmost semi-discretised exponent λ (Im λ ≥ 0) at one (V, l) with r steps per delay.
    With a guess of λ [1/s]: the fast verified Newton from it (the dense eigenvalues if that fails)."""
    if guess is not None:
        z, _ = _fast_dominant(p, towing_speed, caster_length, steps, guess)
        if z is not None:
            return _exponent(z, _step(p, towing_speed, steps))
    row = spectral_data(p, towing_speed, [caster_length], [steps])[0]
    return complex(row[1], row[2])


def crossing_is_dominant(p: ModelParameters, towing_speed, omega, caster_length, steps: int) -> bool:
    """Is the root near iω [rad/s] the dominant one of the semi-discretised map at (V, l) with
    r = steps per delay (the verified Newton from it; its frequency within 5 % of ω)? Where
    it is on both sides of a crossing, the crossing changes the stability of rectilinear rolling."""
    z, _ = _fast_dominant(p, towing_speed, caster_length, int(steps), [1j * omega])
    return z is not None and abs(_exponent(z, _step(p, towing_speed, steps)).imag - omega) <= 0.05 * omega


def solve_crossing(p: ModelParameters, l, lo, hi, lam_lo, lam_hi, r, r_ref, fast=False, guess=None):
    """(V, ω, steps) of the stability crossing in [lo, hi] at caster length l, where the
    semi-discretised exponents at the ends are lam_lo, lam_hi (r steps per delay): Newton on
    the map at r_ref steps per delay from guess (V, ω), e.g. the exact crossing, else from the
    interpolated one; if that fails or leaves the bracket, Brent's method on the growth rate
    at r steps, then Newton at r_ref from there (kept if it stays close). fast: growth rates by
    the verified Newton from the crossing mode."""
    frac = lam_lo.real / (lam_lo.real - lam_hi.real)
    omega = (lam_hi if lam_lo.real < 0 else lam_lo).imag  # the crossing mode is rightmost on the unstable side
    start = guess if guess is not None else (lo + frac * (hi - lo), omega)
    found = semi_discretised_boundary(p, *start, l, r_ref)
    if found is not None and lo <= found[0] <= hi:
        return (*found, r_ref)
    seed = (lam_hi if lam_lo.real < 0 else lam_lo) if fast else None
    v_grid = brentq(lambda v: growth_rate(p, v, l, r, guess=seed).real, lo, hi, xtol=1e-10, rtol=1e-10)
    omega_grid = growth_rate(p, v_grid, l, r, guess=seed).imag
    found = semi_discretised_boundary(p, v_grid, omega_grid, l, r_ref)
    if found is not None and abs(found[0] / v_grid - 1) < 0.05:
        return (*found, r_ref)
    return v_grid, omega_grid, r
