"""Piecewise Lagrange collocation on a periodic mesh (seed eqs. 10-17, Fig. 3). Generic.

The dimensionless period [0, 1] is split into m intervals, each carrying a Lagrange
polynomial of degree n through n + 1 equidistant nodes; neighbouring intervals share their end
node, so there are N = m n distinct representation points θ_i = i / N, i = 0..N-1, on a
periodic mesh (θ_N ≡ θ_0). The differentiation matrix assembles each interval's block; at a
shared node the two one-sided derivatives are averaged (seed Fig. 3 adds the overlapping
entries; averaging keeps the row a derivative). Equidistant nodes make the tyre tips, which
move one mesh step per time step, land on mesh points.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np


def lagrange_derivative_matrix(nodes: np.ndarray) -> np.ndarray:
    """D[j, k] = p_k'(nodes[j]) for the Lagrange basis p_k through `nodes`."""
    nodes = np.asarray(nodes, dtype=float)
    diff = nodes[:, None] - nodes[None, :]
    np.fill_diagonal(diff, 1.0)
    w = 1.0 / np.prod(diff, axis=1)  # barycentric weights
    D = (w[None, :] / w[:, None]) / diff
    np.fill_diagonal(D, 0.0)
    np.fill_diagonal(D, -D.sum(axis=1))
    return D


def lagrange_basis(nodes: np.ndarray, x) -> np.ndarray:
    """B[..., k] = p_k(x) for the Lagrange basis through `nodes` (x any shape)."""
    nodes = np.asarray(nodes, dtype=float)
    x = np.asarray(x, dtype=float)[..., None]
    out = np.ones(x.shape[:-1] + (nodes.size,))
    for k in range(nodes.size):
        others = np.delete(nodes, k)
        out[..., k] = np.prod((x - others) / (nodes[k] - others), axis=-1)
    return out


@dataclass(frozen=True)
class PeriodicMesh:
    """m intervals of degree n on the periodic unit interval."""

    intervals: int
    degree: int

    @property
    def size(self) -> int:
        return self.intervals * self.degree

    @property
    def points(self) -> np.ndarray:
        """θ_i = i / N, i = 0..N-1."""
        return np.arange(self.size) / self.size

    def differentiation_matrix(self) -> np.ndarray:
        """N × N matrix: (du/dθ)_i ≈ Σ_j D_ij u_j for periodic u on the mesh (read-only, built
        once per mesh: the fold curves build an orbit problem at every caster length they visit)."""
        return _periodic_differentiation_matrix(self.intervals, self.degree)

    def open_differentiation_matrix(self) -> np.ndarray:
        """(N + 1) × (N + 1) matrix on the nodes θ_0..θ_N of [0, 1] without periodicity (for
        initial-value problems such as the variational equation): shared interior nodes
        averaged as above, the two ends one-sided."""
        n, N = self.degree, self.size
        local = lagrange_derivative_matrix(np.arange(n + 1) / N)
        D = np.zeros((N + 1, N + 1))
        for i in range(self.intervals):
            idx = i * n + np.arange(n + 1)
            D[np.ix_(idx, idx)] += local
        D[n:N:n] /= 2.0
        return D

    def evaluate(self, values, theta) -> np.ndarray:
        """u(θ) for any θ (taken modulo 1) from the values on the mesh: the interval's polynomial."""
        values = np.asarray(values, dtype=float)
        theta = np.mod(np.asarray(theta, dtype=float), 1.0)
        n, N = self.degree, self.size
        interval = np.minimum((theta * self.intervals).astype(int), self.intervals - 1)
        local = theta * N - interval * n  # position in the interval, in mesh steps [0, n]
        basis = lagrange_basis(np.arange(n + 1.0), local)
        idx = (interval[..., None] * n + np.arange(n + 1)) % N
        return np.sum(basis * values[idx], axis=-1)


@functools.lru_cache(maxsize=16)
def _periodic_differentiation_matrix(intervals: int, degree: int) -> np.ndarray:
    n, N = degree, intervals * degree
    local = lagrange_derivative_matrix(np.arange(n + 1) / N)
    D = np.zeros((N, N))
    for i in range(intervals):
        idx = (i * n + np.arange(n + 1)) % N
        D[np.ix_(idx, idx)] += local
    shared = np.arange(0, N, n)
    D[shared] /= 2.0  # two intervals contributed to each shared node
    D.setflags(write=False)
    return D
