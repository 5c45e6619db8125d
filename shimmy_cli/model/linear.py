"""The linear stability of rectilinear rolling for any caster model: the algorithms the chart,
the Hopf stage and the curves run on a model's linear part.

A model (the brush tyre's `ModelParameters`, or any object with the same methods; see
`model.interface.LinearCaster`) gives its characteristic function D(λ; V, l) and derivatives,
its imaginary-axis residual in the delay phase φ = ωL/V, a frequency bound, its reference
frequency, its memory (delay) and its linearised state space y' = A y + b ∫ w(θ) c·y(t - θ) dθ
for the semi-discretisation. Everything here is built from those: roots and their polish, the
exact crossings, pair counts, onset speeds, the semi-discretised maps and their dominant
eigenvalues. Units: V [m/s], l [m], λ [1/s], ω [rad/s].
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..numerics.newton import solve_complex
from ..numerics.roots import bracketed_roots, brentq, sign_changes, zeros_inside
from ..numerics.semidiscretisation import (
    ReducedCharacteristic,
    dominant_root,
    one_step_map,
    one_step_maps,
    reduced_characteristics,
    rightmost_exponent,
)


def characteristic_function(p, lam, towing_speed, caster_length):
    """D(λ) [N m]: the rectilinear motion has a mode e^{λt} where D(λ) = 0 (the model's own)."""
    return p.characteristic(lam, towing_speed, caster_length)


def characteristic_derivatives(p, lam, towing_speed, caster_length):
    """(∂D/∂λ [N m s], ∂D/∂V [N s]) at fixed l (the model's own)."""
    return p.characteristic_derivatives(lam, towing_speed, caster_length)


def imaginary_axis_residual(p, phi, caster_length):
    """(ω(φ), R(φ)) on the imaginary axis as a function of the delay phase φ = ω L / V (L the
    model's phase length): D(iω; V = ωL/φ) = 0 exactly where R = 0 and ω > 0 (the model's own)."""
    return p.axis_residual(phi, caster_length)


def reference_frequency(p, caster_length):
    """The undelayed natural frequency [rad/s], used to size time steps (the model's own)."""
    return p.reference_frequency(caster_length)


def frequency_bound(p, caster_length) -> float:
    """An upper bound [1/s] on |λ| of every root of D with Re λ ≥ 0 (the model's own)."""
    return p.frequency_bound(caster_length)


def _state_space(p, towing_speed, caster_length):
    """(A, b, c, kernel, delay) of y = (ψ, Ω): y' = A y + b ∫ w(θ) c·y(t - θ) dθ (the model's own)."""
    return p.linear_system(towing_speed, caster_length)


def speed_sensitivity(p, lam, towing_speed, caster_length):
    """dλ/dV [1/m] of a root λ of D, by implicit differentiation."""
    dD_dlam, dD_dV = characteristic_derivatives(p, lam, towing_speed, caster_length)
    return -dD_dV / dD_dlam


def parameter_derivative(p, name: str, lam, towing_speed, caster_length, rel_step=1e-6):
    """∂D/∂θ at λ for the model parameter θ = `name` (any field of the model): the model's own
    where it gives one (`characteristic_parameter_derivative(name, λ, V, l)`, None where it has
    none for that parameter), else a central difference in θ (step rel_step · |θ|, or rel_step
    where θ = 0). ValueError for a name that is no parameter of the model."""
    fields = {f.name for f in dataclasses.fields(p)}
    if name not in fields:
        raise ValueError(f"{name!r} is no parameter of the {p.tyre} model (parameters: {', '.join(sorted(fields))})")
    own = getattr(p, "characteristic_parameter_derivative", None)
    exact = own(name, lam, towing_speed, caster_length) if own is not None else None
    if exact is not None:
        return exact
    value = float(getattr(p, name))
    h = rel_step * (abs(value) if value != 0 else 1.0)
    up, down = dataclasses.replace(p, **{name: value + h}), dataclasses.replace(p, **{name: value - h})
    return (up.characteristic(lam, towing_speed, caster_length) - down.characteristic(lam, towing_speed, caster_length)) / (2 * h)


def parameter_sensitivity(p, name: str, lam, towing_speed, caster_length):
    """dλ/dθ of a root λ of D for the model parameter θ = `name`, by implicit differentiation."""
    dD_dlam, _ = characteristic_derivatives(p, lam, towing_speed, caster_length)
    return -parameter_derivative(p, name, lam, towing_speed, caster_length) / dD_dlam


def polish_roots(p, lam0, towing_speed, caster_length, tol=1e-12, max_iter=50) -> np.ndarray:
    """Newton's method λ ← λ - D/D_λ for D(λ) = 0 from every start in lam0 at once; each root,
    nan where Newton does not settle (step below tol · max(1, |λ|)) within max_iter steps. A
    model with its own compiled Newton (`polish_roots` method) does it there."""
    own = getattr(p, "polish_roots", None)
    if own is not None:
        return own(lam0, towing_speed, caster_length, tol, max_iter)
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


def polish_boundary(p, towing_speed, omega, caster_length):
    """Newton on D(iω; V) = 0 in the unknowns (V, ω) at fixed l. Returns (V, ω) or None."""

    def residual(x):
        return characteristic_function(p, 1j * x[1], x[0], caster_length)

    def jacobian(x):
        dd_dlam, dd_dV = characteristic_derivatives(p, 1j * x[1], x[0], caster_length)
        return dd_dV, 1j * dd_dlam

    return solve_complex(residual, (towing_speed, omega), jacobian)


def exact_boundaries(p, caster_length, v_min, v_max, phi_step=2e-3):
    """All (V, ω) with D(iω; V) = 0, v_min ≤ V ≤ v_max, ω > 0, at one caster length.

    Scans the phase φ = 2aω/V, brackets sign changes of the residual and refines them all at
    once (`roots.bracketed_roots`, to 1e-14). Sorted by V. Does not use any discretisation: an oracle for the chart.
    """
    l, L = caster_length, p.phase_length
    phi_max = frequency_bound(p, l) * L / v_min
    if p.is_neutral(l):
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


def _pair_count_changes(p, caster_length, v_min, v_max):
    """(unstable root pairs of D at v_min, [(V, ±1) at every exact boundary crossing above it,
    by the sign of d Re λ / dV there])."""
    l = caster_length
    start = unstable_pairs_at(p, v_min, l)
    crossings = exact_boundaries(p, l, v_min, v_max) if v_max > v_min else []
    return start, [(V, int(np.sign(speed_sensitivity(p, 1j * omega, V, l).real))) for V, omega in crossings]


def unstable_root_count(p, towing_speed, caster_length) -> int | None:
    """The number of roots of D with Re λ > 0 at (V, l), both of each complex pair, with
    multiplicity: certified by the argument principle (`numerics.roots.zeros_inside`) on the
    rectangle 0 ≤ Re λ ≤ R, |Im λ| ≤ R, R just above the model's `frequency_bound` (which bounds
    |λ| of every root with Re λ ≥ 0). None where a root lies on the imaginary axis (or so near
    it that the winding does not settle): neutral, neither stable nor unstable."""
    V, l = towing_speed, caster_length
    R = 1.05 * frequency_bound(p, l)
    # along the imaginary axis D turns with the delay's phase ωτ: π/8 a sample to start with
    per_edge = max(64, int(np.ceil(2 * R * float(p.delay(V)) / (np.pi / 8))))
    corners = [-1j * R, R - 1j * R, R + 1j * R, 1j * R]
    with np.errstate(all="ignore"):
        return zeros_inside(lambda lam: characteristic_function(p, lam, V, l), corners, [64, 64, 64, per_edge])


def unstable_pairs_at(p, towing_speed, caster_length) -> int:
    """Roots of D with Re λ > 0 and Im λ ≥ 0 at (V, l): zero exactly where the certified count
    (`unstable_root_count`) says none; else the roots Newton finds (`characteristic_roots`),
    at least half the certified count (a pair counts once). Where a root lies on the axis, the
    roots Newton finds."""
    certified = unstable_root_count(p, towing_speed, caster_length)
    if certified == 0:
        return 0
    found = sum(1 for r in characteristic_roots(p, towing_speed, caster_length) if r.real > 0)
    return found if certified is None else max(found, (certified + 1) // 2)


def unstable_pair_counts(p, caster_length, speeds) -> np.ndarray:
    """Number of roots of D with Re λ > 0 and Im λ ≥ 0 (pairs) at each towing speed [m/s]:
    counted at the lowest speed by `unstable_pairs_at`, then changed by ±1 at every exact
    boundary crossing above it. 0 = rectilinear motion stable."""
    speeds = np.asarray(speeds, dtype=float)
    start, changes = _pair_count_changes(p, caster_length, float(speeds.min()), float(speeds.max()))
    counts = np.full(speeds.shape, start)
    for V, change in changes:
        counts[speeds > V] += change
    return counts


def stable_throughout(p, caster_length, v_min, v_max) -> bool:
    """Whether the rectilinear motion is linearly stable at every towing speed in [v_min,
    v_max] m/s: no unstable root at v_min (`unstable_pairs_at`) and no exact boundary
    crossing above it."""
    count, changes = _pair_count_changes(p, caster_length, v_min, v_max)
    return count == 0 and not changes


def onset_speed(p, caster_length, v_min, v_max) -> float:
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


def semi_discretisation_steps(p, towing_speed, caster_length, steps_per_period, min_steps_per_delay):
    """Steps r per delay 2a/V: at least min_steps_per_delay, and steps_per_period per
    reference period 2π/ω_ref (a long delay at low speed needs many steps)."""
    delay = p.delay(np.asarray(towing_speed, dtype=float))
    per_period = np.ceil(delay * reference_frequency(p, caster_length) * steps_per_period / (2 * np.pi))
    return np.maximum(min_steps_per_delay, per_period).astype(int)


def semi_discretised_map(p, towing_speed, caster_length, steps: int):
    """(Φ, h): one-step map of the semi-discretised linear DDE on (ψ, Ω, ψ-history), step h [s]."""
    system = _state_space(p, towing_speed, caster_length)
    return one_step_map(*system, steps), system[-1] / steps


def semi_discretised_maps(p, towing_speed, caster_lengths, steps: int) -> np.ndarray:
    """The one-step maps Φ at one V and several l (equal r steps per delay), stacked: each equal
    to `semi_discretised_map`'s (one batched build)."""
    systems = [_state_space(p, towing_speed, l) for l in caster_lengths]
    _, b, c, _, delay = systems[0]
    return one_step_maps(np.stack([sy[0] for sy in systems]), b, c, [sy[3] for sy in systems], delay, steps)


def semi_discretised_boundary(p, towing_speed, omega, caster_length, steps: int, max_iter=40):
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


def _step(p, towing_speed, steps) -> float:
    """The semi-discretisation step h = (2a/V) / r [s]."""
    return p.delay(towing_speed) / steps


def _exponent(z: complex, h: float) -> complex:
    """λ = ln z / h with Im λ ≥ 0 [1/s], for an eigenvalue z of the one-step map."""
    return complex(np.log(abs(z)) / h, abs(np.angle(z)) / h)


def _fast_dominant(p, towing_speed, caster_length, steps: int, seeds):
    """(dominant eigenvalue z or None, the roots found) of the map by the verified Newton
    (`semidiscretisation.dominant_root`) from the exponents `seeds` [1/s]."""
    chi = ReducedCharacteristic(*_state_space(p, towing_speed, caster_length), int(steps))
    return dominant_root(chi, np.exp(np.atleast_1d(seeds) * _step(p, towing_speed, steps)))


def spectral_data(p, towing_speed: float, caster_lengths, steps, method: str = "dense") -> np.ndarray:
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
                # (a map without delayed coupling, on a neutral line, has r zero eigenvalues: no seeds)
                z, roots = lead[0], [w for w in lead[: LEADING_SEEDS * 2] if w.imag >= 0 and w != 0][:LEADING_SEEDS]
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


def growth_rate(p, towing_speed: float, caster_length: float, steps: int, guess=None):
    """Rightmost semi-discretised exponent λ (Im λ ≥ 0) at one (V, l) with r steps per delay.
    With a guess of λ [1/s]: the fast verified Newton from it (the dense eigenvalues if that fails)."""
    if guess is not None:
        z, _ = _fast_dominant(p, towing_speed, caster_length, steps, guess)
        if z is not None:
            return _exponent(z, _step(p, towing_speed, steps))
    row = spectral_data(p, towing_speed, [caster_length], [steps])[0]
    return complex(row[1], row[2])


def crossing_is_dominant(p, towing_speed, omega, caster_length, steps: int) -> bool:
    """Is the root near iω [rad/s] the dominant one of the semi-discretised map at (V, l) with
    r = steps per delay (the verified Newton from it; its frequency within 5 % of ω)? Where
    it is on both sides of a crossing, the crossing changes the stability of rectilinear rolling."""
    z, _ = _fast_dominant(p, towing_speed, caster_length, int(steps), [1j * omega])
    return z is not None and abs(_exponent(z, _step(p, towing_speed, steps)).imag - omega) <= 0.05 * omega


def solve_crossing(p, l, lo, hi, lam_lo, lam_hi, r, r_ref, fast=False, guess=None):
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
