"""Floquet multipliers of a periodic orbit of a delay equation from the extended Jacobian of
its discretised variational equation (seed eqs. 32-45, Figs. 5-6). Generic.

The orbit lives on the uniform mesh θ_i = i/N of a `PeriodicMesh` (period T). Its variational
equation, in physical time, is

    v'(t_i) = Σ_{k=0..R} B[i, k] v(t_i - k T/N),      B[i, k] a d × d matrix,

with R T/N the largest delay τ_max. On the open mesh θ_{-R}..θ_N the collocation equations at
θ_1..θ_N, (1/T) (D v)_i = Σ_k B[i mod N, k] v_{i-k}, are the rows of the extended Jacobian J
(the modulo operation of the periodic problem dropped). Solving them for v_1..v_N given the
initial segment w0 = v_{-R}..v_0 maps w0 to the final segment w1 = v_{N-R}..v_N: w1 = M w0, M
the monodromy matrix. When τ_max > T the two segments overlap and those rows of M are copies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .collocation import PeriodicMesh


@dataclass(frozen=True)
class Monodromy:
    """The monodromy matrix by its structure (`monodromy_map`): the rows `solved` are `rows`
    (dense), every row copied[k] holds a single 1 at column source[k] (where the delay exceeds
    the period, most of the final segment is a copy of the initial one)."""

    size: int
    solved: np.ndarray
    rows: np.ndarray
    copied: np.ndarray
    source: np.ndarray

    def dense(self) -> np.ndarray:
        M = np.zeros((self.size, self.size))
        M[self.solved] = self.rows
        M[self.copied, self.source] = 1.0
        return M

    def restricted(self, keep: np.ndarray):
        """(a function that returns A = M[keep][:, keep] dense, the product v -> A v), keep:
        sorted indices (where the other columns of M are zero, A has M's nonzero eigenvalues)."""
        pos = np.full(self.size, -1)
        pos[keep] = np.arange(keep.size)
        s_rows = pos[self.solved] >= 0
        c_rows = pos[self.copied] >= 0
        to_s, rows = pos[self.solved[s_rows]], self.rows[s_rows][:, keep]
        to_c, src = pos[self.copied[c_rows]], pos[self.source[c_rows]]

        def product(v):
            v = np.ravel(v)
            out = np.empty(keep.size, dtype=np.result_type(rows, v))
            out[to_s], out[to_c] = rows @ v, v[src]
            return out

        def dense():
            A = np.zeros((keep.size, keep.size))
            A[to_s] = rows
            A[to_c, src] = 1.0
            return A

        return dense, product


def monodromy_map(mesh: PeriodicMesh, period: float, blocks: np.ndarray) -> Monodromy:
    """M as a `Monodromy`, ((R + 1) d) × ((R + 1) d), state ordered component-major (all nodes
    of component 0, then component 1, ...), nodes oldest first. blocks: B, shape (N, R + 1, d, d)."""
    N = mesh.size
    _, K, d, _ = blocks.shape
    R = K - 1
    E = N + R + 1  # extended nodes -R..N, column e + R
    Dm = mesh.open_differentiation_matrix()[1:] / period  # rows θ_1..θ_N, columns θ_0..θ_N
    J = np.zeros((d * N, d * E))
    i = np.arange(1, N + 1)
    nonzero = np.any(blocks != 0, axis=0)  # (K, d, d): which delays each coupling has
    for a in range(d):
        J[a * N : (a + 1) * N, a * E + R : a * E + R + N + 1] += Dm
        for b in range(d):
            delays = np.flatnonzero(nonzero[:, a, b])
            if delays.size:
                K_ab = delays[-1] + 1  # a coupling without delays (e.g. ψ' = Ω) writes one column
                rows = np.broadcast_to((a * N + i - 1)[:, None], (N, K_ab))
                cols = b * E + (i[:, None] - np.arange(K_ab)[None, :]) + R
                J[rows, cols] -= blocks[i % N, :K_ab, a, b]
    cols = np.arange(d * E).reshape(d, E)
    known, unknown = cols[:, : R + 1].ravel(), cols[:, R + 1 :].ravel()
    # nodes 1..N of each component; the initial nodes nothing couples to (the history of a
    # component whose delayed values do not enter) have zero columns and need no solve
    J_known = J[:, known]
    coupled = np.flatnonzero(np.any(J_known != 0, axis=0))
    solution = np.zeros((d * N, known.size))
    solution[:, coupled] = -np.linalg.solve(J[:, unknown], J_known[:, coupled])
    # final segment: nodes N-R..N of each component, at positions a (R + 1) + (e - (N - R))
    e = np.arange(N - R, N + 1)
    comp = np.repeat(np.arange(d), R + 1)
    node = np.tile(e, d)
    where = np.arange(d * (R + 1))
    new = node >= 1
    return Monodromy(
        size=d * (R + 1),
        solved=where[new],
        rows=solution[comp[new] * N + node[new] - 1],
        copied=where[~new],
        source=comp[~new] * (R + 1) + node[~new] + R,
    )


def monodromy(mesh: PeriodicMesh, period: float, blocks: np.ndarray) -> np.ndarray:
    """The dense monodromy matrix of `monodromy_map`."""
    return monodromy_map(mesh, period, blocks).dense()


@dataclass
class Multipliers:
    values: np.ndarray  # all multipliers, by decreasing modulus
    trivial_error: float  # |μ - 1| of the multiplier closest to 1
    mu_max: float  # largest modulus among the others

    @property
    def stable(self) -> bool:
        return bool(self.mu_max < 1.0)


DENSE_MAX = 100  # larger monodromies: the leading multipliers by Arnoldi (ARPACK), not all by QR (2.5 vs 4.5 ms at 90-190 rows)
ARNOLDI_COUNT = 12  # multipliers of largest modulus computed there (the trivial one and the leading 6 among them)
SHORTLIST_MIN = 0.9  # the smallest of those must be below this modulus (a trivial multiplier within 0.1 of 1 is then among them)
ARNOLDI_BASIS = 40  # Krylov basis size (ARPACK's ncv; its default, 2 k + 1 = 25, restarts more: 83 products a call against 66)


def _leading_eigenvalues(dense, product, size) -> np.ndarray:
    """The eigenvalues of A (dense() returns it, product(v) is A v; size rows): all (dense QR)
    for up to DENSE_MAX rows, else the ARNOLDI_COUNT of largest modulus by implicitly restarted
    Arnoldi on the product (to machine precision). The multipliers of a delay equation's
    monodromy accumulate at 0, so the few that decide stability are the well separated
    largest. All of them (dense) where Arnoldi does not converge, or where the smallest it found
    is above SHORTLIST_MIN in modulus (the trivial multiplier, near 1, might be among those left
    out)."""
    if size <= DENSE_MAX:
        return np.linalg.eigvals(dense())
    from scipy.sparse.linalg import ArpackError, LinearOperator, eigs

    operator = LinearOperator((size, size), matvec=product, dtype=float)
    try:
        mu = eigs(operator, k=ARNOLDI_COUNT, ncv=min(ARNOLDI_BASIS, size), which="LM", return_eigenvectors=False, tol=0.0)
    except ArpackError:  # ArpackNoConvergence among them
        return np.linalg.eigvals(dense())
    return mu if np.min(np.abs(mu)) <= SHORTLIST_MIN else np.linalg.eigvals(dense())


def multipliers(M, trivial=True) -> Multipliers:
    """Eigenvalues of M (a matrix or a `Monodromy`) by decreasing modulus (all of them, or the
    leading ARNOLDI_COUNT of a large M, `_leading_eigenvalues`); with trivial=True the one
    closest to 1 is set aside as the trivial multiplier of an autonomous orbit (phase shift)."""
    if not isinstance(M, Monodromy):
        M = np.asarray(M, dtype=float)
        rows = np.arange(M.shape[0])
        M = Monodromy(M.shape[0], rows, M, rows[:0], rows[:0])
    # State components that nothing depends on (zero columns, e.g. the history of Ω when only
    # its present value enters) add zero multipliers only: leave them out of the eigenproblem.
    nonzero = np.any(M.rows != 0, axis=0)
    nonzero[M.source] = True
    used = np.flatnonzero(nonzero)
    mu = _leading_eigenvalues(*M.restricted(used), used.size)
    mu = mu[np.lexsort((-mu.imag, -np.round(np.abs(mu), 12)))]  # a conjugate pair: Im > 0 first
    if not trivial:
        return Multipliers(mu, np.nan, float(np.abs(mu[0])))
    k = int(np.argmin(np.abs(mu - 1.0)))
    rest = np.delete(mu, k)
    return Multipliers(mu, float(abs(mu[k] - 1.0)), float(np.abs(rest).max()) if rest.size else 0.0)


def leading(m: Multipliers, count: int = 6) -> np.ndarray:
    """The `count` largest non-trivial multipliers by modulus (complex; fewer if there are fewer)."""
    mu = m.values
    if np.isfinite(m.trivial_error) and mu.size:
        mu = np.delete(mu, int(np.argmin(np.abs(mu - 1.0))))
    return mu[:count]


@dataclass(frozen=True)
class CycleBifurcation:
    """A multiplier crossing the unit circle between branch points k and k + 1, at the
    fraction s of the way (linear interpolation of its modulus): kind 'fold' (through +1),
    'period_doubling' (through -1) or 'torus' (a complex pair)."""

    point: int
    fraction: float
    kind: str
    multiplier: complex


def crossings(leading_multipliers, arg_tol: float = 0.1) -> list[CycleBifurcation]:
    """Unit-circle crossings along a branch from the leading non-trivial multipliers of its
    points (a sequence of complex arrays sorted by decreasing modulus).

    Between neighbours with n and n' multipliers outside the circle, the one that crossed is
    the (min(n, n') + 1)-th largest at both. It is classified by its argument where its
    modulus passes 1: within arg_tol [rad] of 0 a fold (near a fold the discretisation splits
    the double multiplier 1 into a pair of tiny argument), within arg_tol of π a period
    doubling, else a torus (Neimark-Sacker) bifurcation.
    """
    out = []
    for k in range(len(leading_multipliers) - 1):
        a, b = np.asarray(leading_multipliers[k]), np.asarray(leading_multipliers[k + 1])
        na, nb = int(np.sum(np.abs(a) > 1)), int(np.sum(np.abs(b) > 1))
        if na == nb:
            continue
        i = min(na, nb)
        if i >= a.size or i >= b.size:
            continue
        ma, mb = a[i], b[i]
        s = float((1 - abs(ma)) / (abs(mb) - abs(ma))) if abs(mb) != abs(ma) else 0.5
        mu = complex(ma + s * (mb - ma))
        mu = complex(mu.real, abs(mu.imag)) / abs(mu)
        arg = np.angle(mu)
        kind = "fold" if arg < arg_tol else "period_doubling" if arg > np.pi - arg_tol else "torus"
        out.append(CycleBifurcation(k, s, kind, mu))
    return out
