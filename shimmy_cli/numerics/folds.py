"""Folds of F(u, a; b) = 0 in the parameter a, continued in the second parameter b, by the
minimally augmented system (Govaerts): generic, no physics.

At a fold F_u is singular. With bordering vectors (left null vector β, right null vector γ of
F_u at a nearby point), the bordered matrix M = [[F_u, β], [γᵀ, 0]] stays regular and
M (w, g) = (0, 1) defines a scalar g(u, a, b) that vanishes exactly where F_u is singular. The
fold curve is the zero set of (F, g) in (u, a, b): one more equation than F and one more
parameter, continued by the same pseudo-arclength engine. g's derivatives come from the left
solution Mᵀ (v, h) = (0, 1): ∂g/∂z = -vᵀ (∂F_u/∂z) w, and for z = u that is -vᵀ D_w F_u, the
directional derivative of the Jacobian along w: one pair of Jacobians by central differences
(no Hessian). The b-derivatives are central differences.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


@dataclass
class FoldSystem:
    """The fold condition of F(u, a; b) = 0 as a continuation problem (`numerics.continuation`
    protocol): unknowns x = (u, a), parameter b.

    residual(u, a, b) -> F (n); jacobian(u, a, b) -> (F_u (n × n), F_a (n)); beta, gamma: the
    bordering vectors (updated at every accepted point by `record`); rel_step: the central
    differences' step relative to |u| and |b|; record_extra(u, a, b) -> dict stored per point.
    """

    residual_fn: Callable
    jacobian_fn: Callable
    beta: np.ndarray
    gamma: np.ndarray
    rel_step: float = 1e-6
    record_extra: Callable | None = None
    last: dict = field(default_factory=dict)

    @classmethod
    def at(cls, residual_fn, jacobian_fn, u, a, b, **kw) -> FoldSystem:
        """A fold system bordered with the singular vectors of F_u at (u, a, b)."""
        F_u, _ = jacobian_fn(u, a, b)
        U, _, Vt = np.linalg.svd(F_u)
        return cls(residual_fn, jacobian_fn, U[:, -1].copy(), Vt[-1].copy(), **kw)

    def _bordered(self, F_u):
        n = F_u.shape[0]
        M = np.zeros((n + 1, n + 1))
        M[:n, :n], M[:n, n], M[n, :n] = F_u, self.beta, self.gamma
        return M

    def test_function(self, u, a, b):
        """(g, w, v, F_u, F_a): g = 0 at a fold; w, v the right and left null vectors there."""
        F_u, F_a = self.jacobian_fn(u, a, b)
        M = self._bordered(F_u)
        rhs = np.zeros(M.shape[0])
        rhs[-1] = 1.0
        wg = np.linalg.solve(M, rhs)
        vh = np.linalg.solve(M.T, rhs)
        return wg[-1], wg[:-1], vh[:-1], F_u, F_a

    def residual(self, x, b):
        u, a = x[:-1], x[-1]
        return np.append(self.residual_fn(u, a, b), self.test_function(u, a, b)[0])

    def _db(self, b):
        return self.rel_step * max(1.0, abs(b))

    def jacobian(self, x, b):
        """(∂(F, g)/∂(u, a), ∂(F, g)/∂b)."""
        u, a = x[:-1], x[-1]
        g, w, v, F_u, F_a = self.test_function(u, a, b)
        eps = self.rel_step * max(1.0, float(np.max(np.abs(u)))) / max(float(np.max(np.abs(w))), 1e-300)
        Jp_u, Jp_a = self.jacobian_fn(u + eps * w, a, b)
        Jm_u, Jm_a = self.jacobian_fn(u - eps * w, a, b)
        g_u = -v @ ((Jp_u - Jm_u) / (2 * eps))
        g_a = -v @ ((Jp_a - Jm_a) / (2 * eps))  # ∂/∂a (F_u w) = D_w F_a
        hb = self._db(b)
        F_b = (self.residual_fn(u, a, b + hb) - self.residual_fn(u, a, b - hb)) / (2 * hb)
        g_b = (self.test_function(u, a, b + hb)[0] - self.test_function(u, a, b - hb)[0]) / (2 * hb)
        top = np.column_stack([F_u, F_a])
        return np.vstack([top, np.append(g_u, g_a)]), np.append(F_b, g_b)

    def record(self, x, b):
        """Re-border at the accepted point (the null vectors there), and the extra record."""
        u, a = x[:-1], x[-1]
        _, w, v, _, _ = self.test_function(u, a, b)
        self.gamma, self.beta = w / np.linalg.norm(w), v / np.linalg.norm(v)
        return self.record_extra(u, a, b) if self.record_extra else {}
