"""Periodic orbits (shimmy limit cycles) as a collocation zero problem (seed eqs. 25-31).

Unknowns u = (Ω_0..Ω_{N-1}, ψ_0..ψ_{N-1}, T) on the periodic mesh θ_i = i/N of m piecewise
Lagrange intervals of degree n (periodicity is built into the mesh), towing speed V the
continuation parameter. Equations:

    (1/T) D Ω + (b_t/J_A) Ω - M(ψ; V, T) / J_A = 0      (N, seed eq. 25)
    (1/T) D ψ - Ω = 0                                   (N, seed eq. 26)
    ψ_0 = 0                                              (phase, seed eq. 29)

M is the model's torque on the periodic history (`model.interface.NonlinearCaster`; for the
brush tyre the contact's, `contact.periodic_integrals`: a tip enters at every mesh time, so
tips move one mesh step ds = V T / N per step). Units: rad, rad/s, s, m/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..numerics.collocation import PeriodicMesh
from ..numerics.newton import Inadmissible, NewtonOptions, newton
from .parameters import ModelParameters

MAX_PSI = 1.2  # rad: beyond ~70° of yaw the brush model means nothing (and tips barely move)
MAX_STEPS_PER_PATCH = 4000  # mesh steps for a tip to cross the patch: a wild iterate beyond


@dataclass
class OrbitProblem:
    """jacobian: 'analytic' (forward-mode derivative of the contact torque) or 'dense-fd'
    (the contact block by forward differences, column by column: the reference)."""

    params: ModelParameters
    caster_length: float
    mesh: PeriodicMesh
    jacobian_method: str = "analytic"

    def __post_init__(self):
        self.D = self.mesh.differentiation_matrix()
        self.N = self.mesh.size
        self.J = self.params.inertia(self.caster_length)

    def split(self, u):
        N = self.N
        return u[:N], u[N : 2 * N], u[2 * N]

    def admissible(self, psi, period, towing_speed):
        """Raise Inadmissible for iterates outside the model's domain (T <= 0, V <= 0, huge yaw,
        or a mesh step so short that the patch would take thousands of steps to cross)."""
        if not (period > 0 and towing_speed > 0 and np.max(np.abs(psi)) < MAX_PSI):
            raise Inadmissible(f"T = {period:.3g} s, V = {towing_speed:.3g} m/s, max|ψ| = {np.max(np.abs(psi)):.3g} rad")
        if 2 * self.params.a * self.N / (towing_speed * period) > MAX_STEPS_PER_PATCH:
            raise Inadmissible(f"mesh step too short: T = {period:.3g} s at V = {towing_speed:.3g} m/s")

    def torque(self, psi, period, towing_speed):
        self.admissible(psi, period, towing_speed)
        return self.params.periodic_torque(towing_speed, self.caster_length, psi, period)

    def residual(self, u, towing_speed):
        """F(u; V), length 2N + 1."""
        Om, psi, T = self.split(u)
        p = self.params
        M = self.torque(psi, T, towing_speed)
        r1 = self.D @ Om / T + p.b_t / self.J * Om - M / self.J
        r2 = self.D @ psi / T - Om
        return np.concatenate([r1, r2, [psi[0]]])

    def contact_block(self, psi, T, towing_speed, rel_step=1e-7):
        """(∂M/∂ψ, ∂M/∂T, ∂M/∂V) by the chosen method."""
        self.admissible(psi, T, towing_speed)
        if self.jacobian_method == "analytic":
            return self.params.periodic_torque_derivatives(towing_speed, self.caster_length, psi, T)
        M0 = self.torque(psi, T, towing_speed)
        N = self.N
        dM_dpsi = np.empty((N, N))
        h = rel_step * max(np.max(np.abs(psi)), 1e-6)
        for j in range(N):
            dpsi = psi.copy()
            dpsi[j] += h
            dM_dpsi[:, j] = (self.torque(dpsi, T, towing_speed) - M0) / h
        hT, hV = rel_step * T, rel_step * towing_speed
        dM_dT = (self.torque(psi, T + hT, towing_speed) - M0) / hT
        dM_dV = (self.torque(psi, T, towing_speed + hV) - M0) / hV
        return dM_dpsi, dM_dT, dM_dV

    def jacobian(self, u, towing_speed):
        """(∂F/∂u, ∂F/∂V): the continuation problem's protocol (`numerics.continuation`)."""
        Jac = self.jacobian_matrix(u, towing_speed)
        return Jac[:, :-1], Jac[:, -1]

    def jacobian_matrix(self, u, towing_speed):
        """∂F/∂(u, V), (2N + 1) × (2N + 2): analytic blocks plus the contact block."""
        Om, psi, T = self.split(u)
        N, D, p = self.N, self.D, self.params
        Jac = np.zeros((2 * N + 1, 2 * N + 2))
        Jac[:N, :N] = D / T + p.b_t / self.J * np.eye(N)
        Jac[N : 2 * N, :N] = -np.eye(N)
        Jac[N : 2 * N, N : 2 * N] = D / T
        Jac[:N, 2 * N] = -(D @ Om) / T**2
        Jac[N : 2 * N, 2 * N] = -(D @ psi) / T**2
        Jac[2 * N, N] = 1.0
        dM_dpsi, dM_dT, dM_dV = self.contact_block(psi, T, towing_speed)
        Jac[:N, N : 2 * N] = -dM_dpsi / self.J
        Jac[:N, 2 * N] += -dM_dT / self.J
        Jac[:N, 2 * N + 1] = -dM_dV / self.J
        return Jac

    def variational_blocks(self, u, towing_speed):
        """B[i, k] (N, R + 1, 2, 2) of the variational equation v' = Σ_k B[i, k] v(t_i - k T/N),
        v = (δΩ, δψ), for `numerics.floquet.monodromy` (analytic contact derivative, by delay)."""
        _, psi, T = self.split(u)
        self.admissible(psi, T, towing_speed)
        G = self.params.torque_delay_jacobian(towing_speed, self.caster_length, psi, T)
        B = np.zeros((self.N, G.shape[1], 2, 2))
        B[:, :, 0, 1] = G / self.J
        B[:, 0, 0, 0] = -self.params.b_t / self.J
        B[:, 0, 1, 0] = 1.0
        return B

    def solve(self, towing_speed, u0, tol=1e-10, max_iter=20):
        """Newton at fixed V from u0: (u, converged)."""
        r = newton(
            lambda x: self.residual(x, towing_speed),
            lambda x: self.jacobian(x, towing_speed)[0],
            u0,
            NewtonOptions(tol=tol, max_iter=max_iter),
        )
        return r.x, r.converged

    def guess(self, amplitude, omega):
        """u for ψ = r sin(ωt) (ψ_0 = 0), Ω = ψ', T = 2π/ω."""
        T = 2 * np.pi / omega
        th = self.mesh.points
        psi = amplitude * np.sin(2 * np.pi * th)
        Om = amplitude * omega * np.cos(2 * np.pi * th)
        return np.concatenate([Om, psi, [T]])

    def amplitude(self, u) -> float:
        """ψ_max over the mesh [rad]."""
        return float(np.max(np.abs(self.split(u)[1])))
