"""The stretched string with a brush tread: its linear part in closed form (docs/theory.md,
"String carcass with a brush tread").

A massless carcass string (stiffness k per unit length against the rim [N/m²], relaxation
length σ, free tails outside the patch) carries tread elements of stiffness k_t per unit length
[N/m²] in the patch. A tread element enters at the leading edge undeformed (its tip where the
carcass is) and then keeps its tip's ground position (no sliding: the linear part). With
s = a - x ∈ [0, L] the distance behind the leading edge, L = 2a, d = a - l and a mode e^{λt}
per unit ψ (c = λ/V):

    y(s) = (s - d) + U e^{-cs}             tip's deflection from the rim, U = d + v(0),
    σ² v'' - (1 + κ) v = -κ y              the carcass in the patch, κ = k_t/k,
    v'(0) = v(0)/σ,  v'(L) = -v(L)/σ       its free tails (slopes continuous at both edges),
    M = k [∫_0^L (d - s) v ds + σ (d + σ) v(0) - σ (a + l + σ) v(L)] = ∫ (x - l) f dx,

f = k_t (y - v) the tread's ground force, and D(λ) = J_A λ² + b_t λ - M. With
v = ρ (s - d) + κ U ξ(s) + A e^{-βs} + B e^{-β(L - s)}, ρ = κ/(1 + κ), β = √(1 + κ)/σ and
ξ = (e^{-cs} - e^{-βs}) / (σ² (β² - c²)) (finite at c = β), the two edge conditions and the
entry condition are three linear equations for (A, B, U). D is entire in the right half plane:
there |e^{-cs}| ≤ 1, the carcass's response is a positive operator of norm ρ < 1, and the entry
condition has no nonzero homogeneous solution. Rigid tread (κ → ∞): the glued string of
`string_linear`; no relaxation (σ → 0): the brush with the series stiffness ρ k.
Units: V [m/s], l [m], λ [1/s], D [N m].
"""

from __future__ import annotations

import math

import numpy as np

from ..kernel_cache import compiled
from .brush_linear import axis_solution, patch_moments, second_moment

_RESONANCE = 1e-4  # |β - c| L below which ξ's integral uses the derivative at the midpoint


def tread_ratio(p) -> float:
    """κ = k_t / k [-]."""
    return p.k_tread / p.k


def _solve(p, c, caster_length, yaw=1.0, rear=0.0):
    """(A, B, U, v(0), v(L), patch ∫ (d - s) v ds) for an array of c [1/m]: per unit ψ
    (yaw = 1, rear = 0), or per unit ground force taken off at the rear edge with ψ ≡ 0
    (yaw = 0, rear = 1 [N]: the carcass's slope jumps by rear/(k σ²) there). The three
    equations: v'(0) - v(0)/σ = 0, v'(L) + v(L)/σ = rear-edge jump, U - v(0) = d, with
    ξ(L) = e^{-cL} L g1((β - c) L) / (σ² (β + c)) and ξ'(L) = -c ξ(L) + e^{-βL} / (σ² (β + c)),
    ξ'(0) = 1/(σ² (β + c)); ∫ (d - s) ξ = (G(c) - G(β)) / (σ² (β² - c²)), G the patch moment
    (its divided difference by G' at the midpoint near c = β). Solved mode by mode in a
    compiled loop (`tread_kernels.tread_modes`)."""
    c, l = np.broadcast_arrays(np.asarray(c, dtype=complex), np.asarray(caster_length, dtype=float))
    shape = c.shape
    flat_c = np.array(c.ravel(), dtype=complex)  # writable copies: the kernel's one signature
    flat_l = np.array(l.ravel(), dtype=float)
    out = compiled("tread").tread_modes(
        flat_c, flat_l, p.a, p.sigma, p.k, p.k_tread, second_moment(p, flat_l), float(yaw), float(rear), _RESONANCE
    )
    return tuple(out[:, i].reshape(shape) for i in range(6))


def torque(p, c, caster_length, yaw=1.0, rear=0.0):
    """M per unit ψ [N m] of a mode with c = λ/V [1/m] (array or scalar); with yaw = 0,
    rear = 1: per unit ground force [N] taken off at the rear edge (`_solve`)."""
    a, s, l = p.a, p.sigma, caster_length
    if np.ndim(c) == 0 and np.ndim(l) == 0 and yaw == 1.0 and rear == 0.0:  # one mode: the tracers' case
        l = float(l)
        return compiled("tread").torque_one(complex(c), l, a, s, p.k, p.k_tread, float(second_moment(p, l)), _RESONANCE)
    *_, v0, vL, patch = _solve(p, c, l, yaw, rear)
    return p.k * (patch + s * (a - l + s) * v0 - s * (a + l + s) * vL)


def rear_force(p, c, caster_length):
    """The tread's ground force per unit length at the rear edge per unit ψ [N/m/rad]:
    f(L) = k_t (y(L) - v(L)), y(L) = (L - d) + U e^{-cL}."""
    L, d = 2.0 * p.a, p.a - caster_length
    _, _, U, _, vL, _ = _solve(p, c, caster_length)
    return p.k_tread * ((L - d) + U * np.exp(-c * L) - vL)


def torque_slope(p, c, caster_length):
    """dM/dc [N m²] by a fourth-order central difference (M is analytic in c;
    `tread_kernels._slope`)."""
    c, l = np.broadcast_arrays(np.asarray(c, dtype=complex), np.asarray(caster_length, dtype=float))
    flat_c, flat_l = np.array(c.ravel(), dtype=complex), np.array(l.ravel(), dtype=float)
    out = compiled("tread").torque_slopes(flat_c, flat_l, p.a, p.sigma, p.k, p.k_tread, second_moment(p, flat_l), _RESONANCE)
    return out.reshape(c.shape)


def polish_roots(p, lam0, towing_speed, caster_length, tol=1e-12, max_iter=50):
    """`linear.polish_roots` in one compiled loop (`tread_kernels.newton_roots`): each root
    Newton reaches from the starts lam0, nan where it does not settle."""
    l = float(caster_length)
    lam = np.array(np.ravel(lam0), dtype=complex)
    return compiled("tread").newton_roots(
        lam,
        float(towing_speed),
        l,
        p.a,
        p.sigma,
        p.k,
        p.k_tread,
        float(second_moment(p, l)),
        float(p.inertia(l)),
        float(p.b_t),
        _RESONANCE,
        float(tol),
        int(max_iter),
    )


def _out(lam, value):
    return complex(value) if np.ndim(lam) == 0 else value


def characteristic(p, lam, towing_speed, caster_length):
    """D(λ) = J_A λ² + b_t λ - M(λ/V) [N m]."""
    lam_a = np.asarray(lam, dtype=complex)
    D = p.inertia(caster_length) * lam_a**2 + p.b_t * lam_a - torque(p, lam_a / towing_speed, caster_length)
    return _out(lam, D)


def characteristic_derivatives(p, lam, towing_speed, caster_length):
    """(∂D/∂λ [N m s], ∂D/∂V [N s]) at fixed l."""
    V = towing_speed
    lam_a = np.asarray(lam, dtype=complex)
    c = lam_a / V
    dM = torque_slope(p, c, caster_length)
    return _out(lam, 2.0 * p.inertia(caster_length) * lam_a + p.b_t - dM / V), _out(lam, dM * c / V)


def axis_residual(p, phi, caster_length):
    """(ω(φ), R(φ)) on λ = iω with V = 2aω/φ: there c = iφ/(2a), so M depends on φ alone and
    D = -J ω² + i b_t ω + k I2 - B(φ), B = k I2 + M. With joint damping Im D = 0 fixes
    ω = Im B / b_t and R = Re D / (k I2); without, Re D = 0 fixes ω² and R = Im B / (k (2a)³)."""
    scalar = np.ndim(phi) == 0 and np.ndim(caster_length) == 0
    l, L = (float(caster_length) if scalar else caster_length), 2.0 * p.a
    c = 1j * np.asarray(phi, dtype=float) / L
    bracket = p.k * second_moment(p, l) + torque(p, c, l)
    if scalar:
        bracket = complex(bracket)
    omega, residual = axis_solution(p, l, bracket, scalar)
    return omega, (residual if p.b_t > 0 else bracket.imag / (p.k * L**3))


def sliding_excess(p, towing_speed, caster_length, omega, amplitude):
    """ΔM̂ [N m] to leading order in r for ψ = r cos ωt: the first harmonic of the torque beyond
    its linear part. Only the rear edge slides for small r (the limit μ p vanishes there, the
    linear force f(L) = r Re(F e^{iωt}) does not): a zone of width |f(L)| / (μ p'), p' =
    3 F_z / (2a²) the limit's slope, where the force follows the limit instead of f(L), a force
    D = f(L) |f(L)| / (2 μ p') taken off at the edge (O(r²)). Its first harmonic is
    D̂ = 4 r² |F| F / (3π μ p') (cos θ |cos θ| has 8/(3π)), and the tyre answers it as any
    linear load: ΔM̂ = M_D(iω/V) D̂, M_D the torque per unit force taken off at the rear edge
    (`torque` with yaw = 0, rear = 1). The tread beside the zone takes up part of D over the
    inner length σ/√(1 + κ): M_D → (a + l)/√(1 + κ) as σ → 0, not the brush's (a + l), which
    holds where the zone is wider than that length (r → 0 and σ → 0 do not commute)."""
    c = 1j * omega / towing_speed
    F = complex(rear_force(p, c, caster_length))
    slope = 3.0 * p.Fz / (2.0 * p.a**2)  # p' at the rear edge [N/m²]
    D = 4.0 * amplitude**2 * abs(F) * F / (3.0 * np.pi * p.mu * slope)
    return complex(torque(p, c, caster_length, yaw=0.0, rear=1.0)) * D


def leading_gain(p) -> float:
    """v(0) for the tip deflection y ≡ 1 over the patch [-]: the largest share of the tips'
    deflection the carcass passes to the leading edge (the patch's Green's function is
    positive, so |v(0)| ≤ leading_gain · max|y| for any y), below ρ = κ/(1 + κ) by the free
    tail's pull. From v = ρ + A e^{-βs} + B e^{-β(L - s)} and the tails' two conditions."""
    s, L = p.sigma, 2.0 * p.a
    kappa = tread_ratio(p)
    rho = kappa / (1.0 + kappa)
    beta = math.sqrt(1.0 + kappa) / s
    E = math.exp(-beta * L)
    A, B = np.linalg.solve([[-beta - 1.0 / s, E * (beta - 1.0 / s)], [E * (1.0 / s - beta), beta + 1.0 / s]], [rho / s, -rho / s])
    return float(rho + A + B * E)


def frequency_bound(p, caster_length) -> float:
    """An upper bound [1/s] on |λ| of every root with Re λ ≥ 0. There |e^{-cs}| ≤ 1, so with
    m = max|s - d| the tip's |y| ≤ m + |U|; the carcass |v| ≤ ρ max|y| (its response is a
    positive operator of norm ρ) and at the leading edge |v(0)| ≤ g max|y| (g the
    `leading_gain`), hence |U| ≤ |d| + g (m + |U|), |U| ≤ (|d| + g m)/(1 - g), and
    |M| ≤ k max|v| (∫|d - s| ds + σ (|d| + σ) + σ (a + l + σ)) = C: |D - J λ²| ≤ b_t |λ| + C."""
    a, s, l, L = p.a, p.sigma, caster_length, 2.0 * p.a
    d = a - l
    kappa = tread_ratio(p)
    rho = kappa / (1.0 + kappa)
    g = leading_gain(p)
    m = max(abs(d), abs(L - d))
    U = (abs(d) + g * m) / (1.0 - g)
    vmax = rho * (m + U)
    arm = (d**2 + (L - d) ** 2) / 2.0 if 0.0 <= d <= L else abs(L * (d - a))
    C = p.k * vmax * (arm + s * (abs(d) + s) + s * (abs(a + l) + s))
    J = p.inertia(l)
    return float(math.sqrt(C / J) + p.b_t / J + 1.0)


def side_force(p):
    """The steady side force per unit yaw angle [N/rad] at constant ψ: k ∫ v dx over the whole
    string (the tip y(s) = s + v(0) does not depend on the caster length; l = a here)."""
    s, L = p.sigma, 2.0 * p.a
    kappa = tread_ratio(p)
    beta = math.sqrt(1.0 + kappa) / s
    A, B, U, v0, vL, _ = _solve(p, np.zeros(1), p.a)
    g1_b = patch_moments(beta * L)[0].real
    xi = (L - L * g1_b) / (s**2 * beta**2)  # ∫ ξ ds at c = 0
    patch = kappa / (1.0 + kappa) * L**2 / 2.0 + kappa * U[0] * xi + (A[0] + B[0]) * L * g1_b
    return float((p.k * (patch + s * (v0[0] + vL[0]))).real)


def undelayed_stiffness(p, caster_length):
    """The static torque per unit ψ, -M(0) [N m] (ψ held constant)."""
    return float(-torque(p, 0.0, caster_length).real)


def reference_frequency(p, caster_length):
    """√(static stiffness / J_A) [rad/s], used to size time steps."""
    return np.sqrt(np.abs(undelayed_stiffness(p, caster_length)) / p.inertia(caster_length))


def state_space(p, towing_speed, caster_length):
    """The semi-discretisation's form does not hold: the point entering the patch is an
    algebraic functional of the whole patch (a renewal equation), not a state with a rate."""
    raise NotImplementedError("the string with a tread has no state-space form; the chart counts the exact roots")
