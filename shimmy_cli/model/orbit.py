"""Periodic orbits (shimmy limit cycles) as a collocation zero problem (seed eqs. 25-31).

Unknowns u = (Ω_0..Ω_{N-1}, ψ_0..ψ_{N-1}, [q_1, ..., q_n,] T) on the periodic mesh θ_i = i/N
of m piecewise Lagrange intervals of degree n (periodicity is built into the mesh), towing
speed V the continuation parameter. Equations:

    (1/T) D Ω + (b_t/J_A) Ω - M / J_A = 0      (N, seed eq. 25)
    (1/T) D ψ - Ω = 0                          (N, seed eq. 26)
    (1/T) D q_j - f_j = 0                      (N each, a tyre with states of its own)
    ψ_0 = 0                                    (phase, seed eq. 29)

M is the model's torque on the periodic history. A model without states of its own (the brush
tyre: `model.interface.NonlinearCaster`) gives M as a functional of ψ (the contact's,
`contact.periodic_integrals`: a tip enters at every mesh time, so tips move one mesh step
ds = V T / N per step). A model with states (`model.interface.StatefulCaster`, its
`state_names` not empty) gives M and the states' rates f_j from the histories of Ω, ψ and its
states q_j, which are unknowns of the collocation like ψ. Units: rad, rad/s, s, m/s; the
states' units are the model's (`state_units`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..numerics.collocation import PeriodicMesh
from ..numerics.floquet import monodromy_map
from ..numerics.newton import Inadmissible, NewtonOptions, fd_jacobian, newton
from .parameters import ModelParameters
from .plane import resolve

MAX_PSI = 1.2  # rad: beyond ~70° of yaw the brush model means nothing (and tips barely move)
MAX_STEPS_PER_PATCH = 4000  # mesh steps for a tip to cross the patch: a wild iterate beyond


def state_names(model) -> tuple:
    """The names of a model's tyre states (collocation unknowns beside Ω and ψ): () for a
    model whose torque is a functional of ψ alone (the brush tyre)."""
    return tuple(getattr(model, "state_names", ()))


def orbit_states(model, columns):
    """A model's tyre states q (n, N) from an orbit's columns in the orbits table (None for a
    model without states of its own)."""
    names = state_names(model)
    return np.array([np.asarray(columns[name], dtype=float) for name in names]) if names else None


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
        here, _ = resolve(self.params, self.caster_length)
        self.b_t, self.a = here.b_t, here.a  # the joint damping and the patch at this point
        self.state_names = state_names(self.params)
        self.n_states = len(self.state_names)

    def split(self, u):
        """(Ω, ψ, T) of u."""
        N = self.N
        return u[:N], u[N : 2 * N], u[-1]

    def states(self, u):
        """The tyre states q (n_states, N) of u (no rows for a model without states)."""
        N = self.N
        return u[2 * N : -1].reshape(self.n_states, N)

    def columns(self, u) -> dict:
        """The orbit's mesh values by column of the orbits table: psi, Omega and each state."""
        Om, psi, _ = self.split(u)
        return dict(psi=psi, Omega=Om) | dict(zip(self.state_names, self.states(u), strict=True))

    def vector(self, columns, period):
        """u from the orbits table's columns (`columns`) and the period T [s]."""
        parts = [columns["Omega"], columns["psi"]] + [columns[name] for name in self.state_names]
        return np.concatenate([np.asarray(c, dtype=float) for c in parts] + [[period]])

    def admissible(self, psi, period, towing_speed):
        """Raise Inadmissible for iterates outside the model's domain (T <= 0, V <= 0, huge yaw,
        or a mesh step so short that the patch would take thousands of steps to cross)."""
        if not (period > 0 and towing_speed > 0 and np.max(np.abs(psi)) < MAX_PSI):
            raise Inadmissible(f"T = {period:.3g} s, V = {towing_speed:.3g} m/s, max|ψ| = {np.max(np.abs(psi)):.3g} rad")
        if 2 * self.a * self.N / (towing_speed * period) > MAX_STEPS_PER_PATCH:
            raise Inadmissible(f"mesh step too short: T = {period:.3g} s at V = {towing_speed:.3g} m/s")

    def torque(self, psi, period, towing_speed):
        self.admissible(psi, period, towing_speed)
        return self.params.periodic_torque(towing_speed, self.caster_length, psi, period)

    def _rhs(self, u, towing_speed):
        """(M (N), f (n_states, N)) at u: the torque and the states' rates."""
        Om, psi, T = self.split(u)
        if not self.n_states:
            return self.torque(psi, T, towing_speed), np.zeros((0, self.N))
        self.admissible(psi, T, towing_speed)
        return self.params.periodic_rhs(towing_speed, self.caster_length, psi, Om, self.states(u), T)

    def residual(self, u, towing_speed):
        """F(u; V), length (2 + n_states) N + 1."""
        Om, psi, T = self.split(u)
        M, f = self._rhs(u, towing_speed)
        r1 = self.D @ Om / T + self.b_t / self.J * Om - M / self.J
        r2 = self.D @ psi / T - Om
        r3 = [self.D @ q / T - fj for q, fj in zip(self.states(u), f, strict=True)]
        return np.concatenate([r1, r2, *r3, [psi[0]]])

    def contact_block(self, psi, T, towing_speed, rel_step=1e-7):
        """(∂M/∂ψ, ∂M/∂T, ∂M/∂V) by the chosen method (a model without states of its own)."""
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

    def rhs_block(self, u, towing_speed, rel_step=1e-7):
        """(∂(M, f)/∂(Ω, ψ, q), ∂(M, f)/∂T, ∂(M, f)/∂V) of a model with states, rows and columns
        component-major ((1 + n) N × (2 + n) N), by the chosen method."""
        Om, psi, T = self.split(u)
        self.admissible(psi, T, towing_speed)
        if self.jacobian_method == "analytic":
            return self.params.periodic_rhs_derivatives(towing_speed, self.caster_length, psi, Om, self.states(u), T)
        # columns (Ω, ψ, q), T, V of one forward-difference Jacobian in (u, V)
        d = fd_jacobian(lambda x: np.concatenate(self._rhs(x[:-1], x[-1]), axis=None), np.append(u, towing_speed), rel_step)
        return d[:, :-2], d[:, -2], d[:, -1]

    def jacobian(self, u, towing_speed):
        """(∂F/∂u, ∂F/∂V): the continuation problem's protocol (`numerics.continuation`)."""
        Jac = self.jacobian_matrix(u, towing_speed)
        return Jac[:, :-1], Jac[:, -1]

    def jacobian_matrix(self, u, towing_speed):
        """∂F/∂(u, V), (K + 1) × (K + 2) for K = (2 + n_states) N: analytic blocks plus the
        model's (contact) block."""
        Om, psi, T = self.split(u)
        N, D = self.N, self.D
        K = (2 + self.n_states) * N
        Jac = np.zeros((K + 1, K + 2))
        Jac[:N, :N] = D / T + self.b_t / self.J * np.eye(N)
        Jac[N : 2 * N, :N] = -np.eye(N)
        Jac[N : 2 * N, N : 2 * N] = D / T
        Jac[:N, K] = -(D @ Om) / T**2
        Jac[N : 2 * N, K] = -(D @ psi) / T**2
        Jac[K, N] = 1.0
        if not self.n_states:
            dM_dpsi, dM_dT, dM_dV = self.contact_block(psi, T, towing_speed)
            Jac[:N, N : 2 * N] = -dM_dpsi / self.J
            Jac[:N, K] += -dM_dT / self.J
            Jac[:N, K + 1] = -dM_dV / self.J
            return Jac
        d_x, d_T, d_V = self.rhs_block(u, towing_speed)
        for j, q in enumerate(self.states(u)):
            rows = slice((2 + j) * N, (3 + j) * N)
            Jac[rows, rows] = D / T
            Jac[rows, K] = -(D @ q) / T**2
        # M's rows enter the Ω equation divided by -J, the rates' rows the states' equations by -1
        weight = np.concatenate([np.full(N, 1.0 / self.J), np.ones(self.n_states * N)])
        rows = np.r_[0:N, 2 * N : K]
        Jac[rows, :K] -= weight[:, None] * d_x
        Jac[rows, K] -= weight * d_T
        Jac[rows, K + 1] = -weight * d_V
        return Jac

    def monodromy(self, u, towing_speed, phases=1):
        """The orbit's monodromy: the model's own (`orbit_monodromy`, a tyre whose contact keeps
        a state of its own, the tread's tips) or from the variational blocks
        (`numerics.floquet.monodromy_map`), averaged over `phases` sub-step shifts of the
        orbit (`averaged_blocks`; not for a model's own)."""
        Om, psi, T = self.split(u)
        if self.own_monodromy:
            self.admissible(psi, T, towing_speed)
            return self.params.orbit_monodromy(towing_speed, self.caster_length, psi, Om, T, self.mesh)
        return monodromy_map(self.mesh, T, self.averaged_blocks(u, towing_speed, phases))

    @property
    def own_monodromy(self) -> bool:
        """Whether the model builds the orbit's monodromy itself (`orbit_monodromy`: the tread's
        tips are a state of their own), so that no variational blocks are averaged."""
        return hasattr(getattr(self.params, "base", self.params), "orbit_monodromy")

    def shifted(self, u, offset: float):
        """u with every mesh column (Ω, ψ, the states) taken at θ_i + offset / N, a fraction
        `offset` of a mesh step later, from the collocation polynomial; T unchanged."""
        K = (2 + self.n_states) * self.N
        theta = (self.mesh.points + offset / self.N) % 1.0
        columns = u[:K].reshape(-1, self.N)
        return np.concatenate([np.concatenate([self.mesh.evaluate(c, theta) for c in columns]), u[K:]])

    def averaged_blocks(self, u, towing_speed, phases: int):
        """`variational_blocks` averaged over the orbit shifted by the sub-step offsets
        (k + 1/2) / phases - 1/2, k = 0..phases-1 (symmetric about 0, so a smooth coefficient
        keeps its value to second order). Why: the contact's tips enter at mesh instants, and
        the slope kinks that sliding leaves in the patch (where a sliding zone retreats, the
        material that slid and stuck again meets material that never slid) are convected with
        the tips while their position between tips moves with the orbit's phase; the torque's
        error is second order but a sawtooth in that phase, so its derivative, the variational
        equation's coefficient, is only first order (docs/theory.md). The average over the
        entry phase removes the sawtooth. phases = 1: the blocks of the orbit itself."""
        if phases <= 1:
            return self.variational_blocks(u, towing_speed)
        offsets = (np.arange(phases) + 0.5) / phases - 0.5
        blocks = [self.variational_blocks(self.shifted(u, d), towing_speed) for d in offsets]
        delays = max(b.shape[1] for b in blocks)  # a shift may keep a tip one step longer
        total = np.zeros((self.N, delays) + blocks[0].shape[2:])
        for b in blocks:
            total[:, : b.shape[1]] += b
        return total / phases

    def variational_blocks(self, u, towing_speed):
        """B[i, k] (N, R + 1, d, d) of the variational equation v' = Σ_k B[i, k] v(t_i - k T/N),
        v = (δΩ, δψ, δq_1, ...), d = 2 + n_states, for `numerics.floquet.monodromy` (the model's
        analytic derivative, by delay)."""
        Om, psi, T = self.split(u)
        self.admissible(psi, T, towing_speed)
        if not self.n_states:
            G = self.params.torque_delay_jacobian(towing_speed, self.caster_length, psi, T)
            B = np.zeros((self.N, G.shape[1], 2, 2))
            B[:, :, 0, 1] = G / self.J
        else:
            # G[i, k, r, c]: ∂(M, f_1, ...)_r(t_i) / ∂(Ω, ψ, q_1, ...)_c(t_i - k T/N)
            G = self.params.rhs_delay_blocks(towing_speed, self.caster_length, psi, Om, self.states(u), T)
            d = 2 + self.n_states
            B = np.zeros((self.N, G.shape[1], d, d))
            B[:, :, 0, :] = G[:, :, 0, :] / self.J
            B[:, :, 2:, :] = G[:, :, 1:, :]
        B[:, 0, 0, 0] += -self.b_t / self.J
        B[:, 0, 1, 0] += 1.0
        return B

    def solve(self, towing_speed, u0, tol=1e-10, max_iter=20, reuse=1, stall=None):
        """Newton at fixed V from u0: (u, converged); reuse > 1: each Jacobian serves up to that
        many iterations (`NewtonOptions.reuse`; max_iter then counts iterations, not Jacobians);
        stall: give up after that many iterations in a row that do not halve the residual."""
        r = newton(
            lambda x: self.residual(x, towing_speed),
            lambda x: self.jacobian(x, towing_speed)[0],
            u0,
            NewtonOptions(tol=tol, max_iter=max_iter, reuse=reuse, stall=stall),
        )
        return r.x, r.converged

    def guess(self, amplitude, omega, towing_speed=None):
        """u for ψ = r sin(ωt) (ψ_0 = 0), Ω = ψ', T = 2π/ω; a model's states are solved for
        on that yaw history (their equations alone, by Newton from zero: towing speed V
        needed then)."""
        T = 2 * np.pi / omega
        th = self.mesh.points
        psi = amplitude * np.sin(2 * np.pi * th)
        Om = amplitude * omega * np.cos(2 * np.pi * th)
        u = np.concatenate([Om, psi, np.zeros(self.n_states * self.N), [T]])
        if self.n_states:
            u = self._states_solved(u, towing_speed)
        return u

    def _states_solved(self, u, towing_speed, iterations=8):
        """u with its states solved for at fixed Ω, ψ and T (a few Newton steps)."""
        N = self.N
        rows = slice(2 * N, (2 + self.n_states) * N)
        for _ in range(iterations):
            r = self.residual(u, towing_speed)[rows]
            if np.max(np.abs(r)) < 1e-13 * max(1.0, np.max(np.abs(u[rows]))):
                break
            step = np.linalg.solve(self.jacobian_matrix(u, towing_speed)[rows, rows], r)
            u = u.copy()
            u[rows] -= step
        return u

    def scale(self, amplitude, period, guess):
        """The size of each unknown for the arclength metric: Ω ~ r 2π/T, ψ ~ r, each state by
        its largest value on `guess`, T."""
        N = self.N
        states = [np.full(N, max(float(np.max(np.abs(q))), 1e-12)) for q in self.states(guess)]
        return np.concatenate([np.full(N, amplitude * 2 * np.pi / period), np.full(N, amplitude), *states, [period]])

    def amplitude(self, u) -> float:
        """ψ_max over the mesh [rad]."""
        return float(np.max(np.abs(self.split(u)[1])))
