"""The tread's contact on a periodic yaw history: the collocation's torque, its exact
derivatives and the orbit's monodromy (docs/theory.md, "String carcass with a brush tread":
periodic orbits).

The orbit's mesh t_i = i T/N (ψ_i given) is also the contact's clock: mesh instant i is the
middle of a step of the simulator's kind (`tread_simulate`), tips a spacing h = V T/N apart at
their stations; the torque M_i is the contact's at yaw ψ_i, and the step ends at the yaw
ψ(t_i + T/(2N)) ≈ (3 ψ_{i+1} + 6 ψ_i - ψ_{i-1}) / 8 (third order, and causal: the torque at
instant i depends on ψ_j for j ≤ i only). The periodic contact is the tips' state that repeats
after N steps, reached by running periods (the memory decays as e^{-V t / σ} at most and the
tips renew every transit 2a/V). M depends on V and T only through h.

On a converged orbit the contact is linear in the perturbations with the sliding sets frozen
(a sliding tip's force stays on its limit): a perturbation of the tips' ground positions G
moves one spacing per step; the entering tip and the re-anchored sliding tips are linear
functionals of the patch. One pass over the period with the unit perturbations of G_0 and of
every ψ_j carried as columns gives δM_i = q_i δG_0 + Σ_j H_ij δψ_j and δG_N = Φ δG_0 + B δψ:
the periodic Jacobian ∂M/∂ψ = H + Q (I - Φ)^{-1} B exactly (no truncated memory), and the
monodromy of the variational equation on the state (δΩ, δψ, δψ_{-1}, δG) at t = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from . import tread_kernels as kernels
from .tread_contact import TreadPatch

TOL = 1e-13  # the tips' state repeats to this fraction of its size
_WARM: dict = {}  # the last periodic state (stations, G) by (model, l, N, tips): the next call's start
_CLOSURE: dict = {}  # LU of I - Φ of the last linearisation, by the same key: a Newton step


def step_ends(psi) -> np.ndarray:
    """ψ at each step's end t_i + T/(2N) from the mesh values (third-order, causal)."""
    psi = np.asarray(psi, dtype=float)
    return (3.0 * np.roll(psi, -1) + 6.0 * psi - np.roll(psi, 1)) / 8.0


@dataclass
class PeriodicContact:
    """The periodic contact on one history: the torque M [N m] at the mesh instants, the tips'
    ground positions G0 [m] at the period's start, and what the linearisation needs per instant
    (forces [N/m], sliding sets and rear deficits [N] at the torque and at the step's end)."""

    patch: TreadPatch
    M: np.ndarray
    G0: np.ndarray
    records: tuple
    periods: int
    key: tuple  # (model, l, N, tips): what a warm start and a closure are kept by


def _records(N: int, n: int) -> tuple:
    f, s, r = np.zeros((N, n)), np.zeros((N, n), dtype=np.bool_), np.zeros(N)
    return f, s, r, f.copy(), s.copy(), r.copy()


def periodic_contact(p, towing_speed, caster_length, psi, period) -> PeriodicContact:
    """The contact that repeats over the period of the mesh history ψ [rad] (N values)."""
    psi = np.array(psi, dtype=float)  # a writable copy: numba compiles read-only arrays apart
    N = psi.size
    h = towing_speed * period / N
    patch = TreadPatch.build(p, h, caster_length)
    n = patch.size
    key = (p, float(caster_length), N, n)
    G = _warm_start(key, patch.x)
    slip, sign = np.zeros(n, dtype=np.bool_), np.zeros(n)
    ends = step_ends(psi)
    lead = (np.ascontiguousarray(patch.lead[0]), float(patch.lead[1]), float(patch.lead_arm))
    rec = _records(N, n)
    closure = _CLOSURE.get(key)
    # enough periods for the slowest memory (the carcass's e^{-Vt/σ} and the patch's transit)
    most = 20 + math.ceil(40.0 * (2.0 * p.a + p.sigma) / (towing_speed * period))
    previous = None
    for done in range(1, most + 1):
        start = G.copy()
        M = kernels.periodic_pass(G, slip, sign, psi, ends, patch.operators, patch.weight_arm, patch.rear_arm, *lead, rec)
        change = np.max(np.abs(G - start))
        goal = TOL * max(np.max(np.abs(G)), 1e-300)
        if change <= goal:
            break
        if previous is not None and change < previous:
            rho = change / previous  # the contraction: what further periods would still change
            if change * rho / (1.0 - rho) <= goal:
                break
        previous = change
        if closure is not None and done == 1:
            # a neighbour's linearisation: G* = G_0 + (I - Φ)^{-1} (P(G_0) - G_0) to first order
            G = start + scipy.linalg.lu_solve(closure, G - start)
            previous = None
    _WARM.clear()  # one entry: the continuation's next iterate is this one's neighbour
    _WARM[key] = (patch.x, G.copy())
    return PeriodicContact(patch, M, G.copy(), rec, done, key)


def _warm_start(key, x) -> np.ndarray:
    """The tips' ground positions [m] to start from: the last periodic state's, interpolated to
    the stations x where the spacing changed the tips' count (a neighbour on the branch), else
    zeros."""
    for (p, l, N, _), (x_last, G_last) in _WARM.items():
        if (p, l, N) == key[:3]:
            return G_last.copy() if x_last.size == x.size else np.interp(x, x_last[::-1], G_last[::-1])
    return np.zeros(x.size)


_LAST: dict = {}  # the last periodic contact by its history: residual and Jacobian share it


def contact(p, towing_speed, caster_length, psi, period) -> PeriodicContact:
    """`periodic_contact`, kept for the next call on the same history (Newton asks for the
    residual and then the Jacobian at one iterate)."""
    psi = np.ascontiguousarray(psi, dtype=float)
    key = (p, float(towing_speed) * float(period), float(caster_length), psi.tobytes())
    if key not in _LAST:
        _LAST.clear()
        _LAST[key] = periodic_contact(p, towing_speed, caster_length, psi, period)
    return _LAST[key]


def torque_derivatives(p, towing_speed, caster_length, psi, period, rel_step=1e-6):
    """(∂M/∂ψ (N × N), ∂M/∂T, ∂M/∂V): the first exact (`linearise`), the others through the
    spacing h = V T / N, by a difference in T (one-sided, away from a change of the tips' count)."""
    pc = contact(p, towing_speed, caster_length, psi, period)
    dM_dpsi = linearise(pc, psi).periodic_jacobian()
    for step in (rel_step, -rel_step):
        other = periodic_contact(p, towing_speed, caster_length, psi, period * (1.0 + step))
        if other.patch.size == pc.patch.size:
            break
    dM_dT = (other.M - pc.M) / (step * period)
    return dM_dpsi, dM_dT, dM_dT * period / towing_speed


def state_on_orbit(p, towing_speed, caster_length, psi, Omega, period):
    """The simulator's state (`tread_simulate.TreadState`) at t = 0 of the orbit: ψ_0, Ω_0 and
    the periodic contact's ground positions at the period's start (half a step before t = 0:
    the simulator's steps start where the mesh's are centred, an O(h) offset)."""
    from .tread_simulate import TreadState

    pc = contact(p, towing_speed, caster_length, psi, period)
    return TreadState(t=0.0, psi=float(psi[0]), Omega=float(Omega[0]), s=p.a - pc.patch.x, G=pc.G0.copy())


@dataclass
class Linearisation:
    """δM_i = Q[i] δG_0 + H[i] δψ (i = 0..N, instant N the next period's 0), δG_N = Φ δG_0 +
    B δψ, the ψ columns j = -1..N (column j + 1); units N m/m, N m/rad, 1, m/rad."""

    Q: np.ndarray
    H: np.ndarray
    Phi: np.ndarray
    B: np.ndarray

    def periodic_jacobian(self) -> np.ndarray:
        """∂M_i/∂ψ_j (N × N) for periodic perturbations."""
        N = self.H.shape[0] - 1
        wrap = np.zeros((N + 2, N))
        wrap[np.arange(1, N + 1), np.arange(N)] = 1.0
        wrap[0, N - 1] = wrap[N + 1, 0] = 1.0  # ψ_{-1} = ψ_{N-1}, ψ_N = ψ_0
        n = self.Phi.shape[0]
        G0 = np.linalg.solve(np.eye(n) - self.Phi, self.B @ wrap)
        return (self.H @ wrap + self.Q @ G0)[:N]


def linearise(pc: PeriodicContact, psi) -> Linearisation:
    """The periodic contact's response to perturbations of G_0 and of each ψ_j: one pass over
    the period with the sliding sets of the converged contact (`tread_kernels.linearise`)."""
    pa = pc.patch
    lead_row, lead_rear = pa.lead
    args = (pa.arm, pa.weight_arm, pa.rear_arm, pa.influence, pa.inverse, pa.rear_influence)
    args += ((np.ascontiguousarray(lead_row), float(lead_rear), float(pa.lead_arm)), pa.gap, pa.spacing, pa.rear_slope)
    dM, state = kernels.linearise(pc.records, *args, pa.k_tread)
    n = pa.size
    lin = Linearisation(dM[:, :n], dM[:, n:], state[:, :n], state[:, n:])
    _CLOSURE.clear()
    _CLOSURE[pc.key] = scipy.linalg.lu_factor(np.eye(n) - lin.Phi)
    return lin


def monodromy(lin: Linearisation, mesh, period, inertia, damping) -> np.ndarray:
    """The monodromy matrix of the orbit's variational equation J δΩ' + b δΩ = δM, δψ' = δΩ
    collocated on `mesh` (period T [s]), on the state (δΩ, δψ, δψ_{-1}, δG) at t = 0."""
    N, n = lin.H.shape[0] - 1, lin.Phi.shape[0]
    Dm = mesh.open_differentiation_matrix()[1:] / period  # rows θ_1..θ_N, columns θ_0..θ_N
    # unknowns x = (δΩ_1..N, δψ_1..N); known w0 = (δΩ_0, δψ_0, δψ_{-1}, δG_0)
    A = np.zeros((2 * N, 2 * N))
    W = np.zeros((2 * N, 3 + n))
    H, Q = lin.H[1:], lin.Q[1:]  # instants 1..N; H's columns ψ_{-1}, ψ_0, ψ_1..ψ_N
    A[:N, :N] = Dm[:, 1:] + damping / inertia * np.eye(N)
    A[:N, N:] = -H[:, 2:] / inertia
    W[:N, 0] = Dm[:, 0]
    W[:N, 1] = -H[:, 1] / inertia
    W[:N, 2] = -H[:, 0] / inertia
    W[:N, 3:] = -Q / inertia
    A[N:, :N] = -np.eye(N)
    A[N:, N:] = Dm[:, 1:]
    W[N:, 1] = Dm[:, 0]
    x = -np.linalg.solve(A, W)  # (2N, 3 + n): x = X w0
    M = np.zeros((3 + n, 3 + n))
    M[0] = x[N - 1]  # δΩ_N
    M[1] = x[2 * N - 1]  # δψ_N
    M[2] = x[2 * N - 2] if N > 1 else np.eye(3 + n)[1]  # δψ_{N-1}
    # δG_N = Φ δG_0 + B (δψ_{-1}, δψ_0, δψ_1..N)
    M[3:, 3:] = lin.Phi
    M[3:, 2] += lin.B[:, 0]
    M[3:, 1] += lin.B[:, 1]
    M[3:] += lin.B[:, 2:] @ x[N:]
    return M
