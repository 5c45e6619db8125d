"""Fold-of-cycles curves in (V, l): where the shimmy cycles of one section turn back in V.

Two kinds of fold (issue 12's kinks): a smooth fold, where the collocation Jacobian F_u is
singular (`numerics.folds.FoldSystem`, the minimally augmented system), and a non-smooth fold,
where the branch turns at a kink: the damped sections' folds are of this kind, the branch
turning where a second sliding zone is born ahead of the rear one (a sticking tip's trial
deformation touching the sliding limit). There F_u does not pass through singularity; its
determinant changes sign by a jump. The kink condition

    h(u; V, l) = max over tips ahead of x_split, at every mesh time, of |q_trial| - L(x) = 0

(the line of trial deformations between two tips lies below the limit wherever its ends do,
L being concave, so the first contact is at a tip) is continued together with F = 0 in
(u, V, l): `KinkFoldProblem`. Units: V [m/s], l [m], deformations [m].
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..numerics.collocation import PeriodicMesh
from .contact import periodic_contact, sliding_limit
from .orbit import OrbitProblem
from .parameters import ModelParameters

FD_REL = 1e-7  # relative step of the central differences in l and of h's gradient


@dataclass
class Orbits:
    """The collocation problem at any caster length (cached per l)."""

    params: ModelParameters
    mesh: PeriodicMesh

    def __post_init__(self):
        self._at = functools.lru_cache(maxsize=16)(lambda l: OrbitProblem(self.params, l, self.mesh))

    def at(self, l) -> OrbitProblem:
        return self._at(float(l))

    def residual(self, u, V, l):
        return self.at(l).residual(u, V)

    def jacobian(self, u, V, l):
        return self.at(l).jacobian(u, V)

    def d_dl(self, u, V, l):
        """∂F/∂l by central differences."""
        h = FD_REL * max(abs(l), 0.1)
        return (self.residual(u, V, l + h) - self.residual(u, V, l - h)) / (2 * h)


def sliding_zones(p: ModelParameters, u, V, l, N):
    """(front-most x of the rear sliding zone [m], the contact field) of the orbit u."""
    psi, T = u[N : 2 * N], u[2 * N]
    field = periodic_contact(p, V, l, psi, T)
    rear = field.sliding & (field.x < 0)
    return (float(field.x[rear].max()) if rear.any() else -p.a), field


def kink_margin(p: ModelParameters, u, V, l, N, x_split) -> float:
    """h: the largest |q_trial| / L(x) - 1 of the tips at x_split ≤ x < a over the period
    (negative: no sliding there; 0: a sliding zone is born). Relative to the limit: near the
    leading edge both q and L vanish, and the plain excess |q| - L would tend to 0 there."""
    psi, T = u[N : 2 * N], u[2 * N]
    field = periodic_contact(p, V, l, psi, T)
    limit = sliding_limit(p, field.x)
    ahead = (field.x >= x_split) & (field.x < p.a) & (limit > 0)
    ratio = np.abs(field.q_trial[ahead]) / limit[ahead] - 1.0
    return float(ratio.max()) if ratio.size else -1.0


def split_between_zones(p: ModelParameters, u, V, l, N) -> float:
    """x_split half way between the rear zone's front and the tip closest to sliding ahead of it."""
    rear_front, field = sliding_zones(p, u, V, l, N)
    limit = sliding_limit(p, field.x)
    ahead = (field.x > rear_front + 0.05 * p.a) & (field.x < p.a) & (limit > 0)
    ratio = np.where(ahead, np.abs(field.q_trial) / np.where(limit > 0, limit, 1.0), -np.inf)
    x_new = float(field.x.flat[int(np.argmax(ratio))])
    return 0.5 * (rear_front + x_new)


@dataclass
class KinkFoldProblem:
    """F(u, V; l) = 0 with h(u, V; l) = 0 as a
    continuation problem in x = (u, V), parameter l. x_split follows the zones from point to
    point (`record`); stops where the cycle has shrunk below stop_amplitude [rad] (the curve
    ends at a degenerate Hopf point) or V leaves [v_min, v_max]."""

    orbits: Orbits
    x_split: float
    v_min: float
    v_max: float
    stop_amplitude: float
    data: dict = field(default_factory=dict)

    @property
    def N(self):
        return self.orbits.mesh.size

    def _h(self, u, V, l):
        p = self.orbits.params
        return kink_margin(p, u, V, l, self.N, self.x_split)

    def residual(self, x, l):
        u, V = x[:-1], x[-1]
        return np.append(self.orbits.residual(u, V, l), self._h(u, V, l))

    def jacobian(self, x, l):
        u, V = x[:-1], x[-1]
        N = self.N
        F_u, F_V = self.orbits.jacobian(u, V, l)
        grad = np.zeros(x.size + 1)  # ∂h/∂(u, V, l): it depends on ψ, T, V and l only
        for k in [*range(N, 2 * N + 1), x.size - 1, x.size]:
            full = np.append(x, l)
            step = FD_REL * max(abs(full[k]), 1e-3 if k < 2 * N else 0.1)
            hi, lo = full.copy(), full.copy()
            hi[k] += step
            lo[k] -= step
            grad[k] = (self._h(hi[:-2], hi[-2], hi[-1]) - self._h(lo[:-2], lo[-2], lo[-1])) / (2 * step)
        top = np.column_stack([F_u, F_V])
        J = np.vstack([top, grad[:-1]])
        return J, np.append(self.orbits.d_dl(u, V, l), grad[-1])

    def record(self, x, l):
        u, V = x[:-1], x[-1]
        problem = self.orbits.at(l)
        return {"T": float(u[-1]), "psi_max": problem.amplitude(u)}

    def stop(self, x, l):
        u, V = x[:-1], x[-1]
        return self.orbits.at(l).amplitude(u) < self.stop_amplitude or not self.v_min <= V <= self.v_max
