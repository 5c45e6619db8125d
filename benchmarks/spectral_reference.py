"""An independent reference for the linear chart: Chebyshev collocation of the infinitesimal
generator of the linearised caster DDE (Breda, Maset & Vermiglio's method), written from the
equation of motion in docs/theory.md, sharing no code with shimmy's semi-discretisation.

    J_A ψ'' + b_t ψ' = -k I2 ψ(t) + ∫_0^τ w(θ) ψ(t - θ) dθ,  τ = 2a/V,
    I2 = 2 a l² + 2 a³/3,  w(θ) = k (a - l) V (a - l - V θ),  J_A = J_C + m (lC/l · l)².

The state y = (ψ, Ω) on [-τ, 0] is collocated at N + 1 Chebyshev points; the generator's
eigenvalues approximate the characteristic roots, spectrally in N.
"""

from __future__ import annotations

import numpy as np


def chebyshev(N: int):
    """Chebyshev points x_k = cos(kπ/N) on [-1, 1], the differentiation matrix, and the
    Clenshaw-Curtis weights (Trefethen, Spectral Methods in MATLAB, cheb and clencurt)."""
    k = np.arange(N + 1)
    x = np.cos(np.pi * k / N)
    c = np.where((k == 0) | (k == N), 2.0, 1.0) * (-1.0) ** k
    X = x[:, None] - x[None, :]
    D = np.outer(c, 1.0 / c) / (X + np.eye(N + 1))
    D -= np.diag(D.sum(axis=1))
    theta = np.pi * k / N
    w = np.zeros(N + 1)
    v = np.ones(N - 1)
    if N % 2 == 0:
        w[0] = w[N] = 1.0 / (N**2 - 1)
        for j in range(1, N // 2):
            v -= 2.0 * np.cos(2 * j * theta[1:-1]) / (4 * j**2 - 1)
        v -= np.cos(N * theta[1:-1]) / (N**2 - 1)
    else:
        w[0] = w[N] = 1.0 / N**2
        for j in range(1, (N - 1) // 2 + 1):
            v -= 2.0 * np.cos(2 * j * theta[1:-1]) / (4 * j**2 - 1)
    w[1:-1] = 2.0 * v / N
    return x, D, w


def generator(p, V: float, l: float, N: int = 40, cheb=None) -> np.ndarray:
    """The 2(N+1) × 2(N+1) collocated generator; unknowns (ψ_0..ψ_N, Ω_0..Ω_N) at θ_k = τ(x_k - 1)/2."""
    x, D, cc = cheb or chebyshev(N)
    tau = 2.0 * p.a / V
    J = p.J_C + p.mass * (p.lC_over_l * l) ** 2
    I2 = 2 * p.a * l**2 + 2 * p.a**3 / 3
    s = tau * (x - 1.0) / 2.0  # node times in [-τ, 0], s_0 = 0
    kernel = p.k * (p.a - l) * V * (p.a - l - V * (-s))  # w(θ) at θ = -s
    quad = cc * tau / 2.0 * kernel  # ∫_0^τ w(θ) ψ(-θ) dθ ≈ Σ quad_k ψ_k
    n = N + 1
    G = np.zeros((2 * n, 2 * n))
    Ds = D * (2.0 / tau)
    G[:n, :n] = Ds  # ψ' = D ψ at the history nodes
    G[n:, n:] = Ds
    # row 0 of each block: the equation of motion at θ = 0 replaces the derivative there
    G[0, :] = 0.0
    G[0, n] = 1.0  # ψ'(0) = Ω(0)
    G[n, :] = 0.0
    G[n, 0] = -p.k * I2 / J
    G[n, :n] += quad / J
    G[n, n] = -p.b_t / J
    return G


def rightmost_root(p, V: float, l: float, N: int = 40, cheb=None) -> complex:
    """The rightmost eigenvalue λ (Im λ ≥ 0) of the collocated generator [1/s]."""
    lam = np.linalg.eigvals(generator(p, V, l, N, cheb))
    k = int(np.argmax(lam.real))
    return complex(lam[k].real, abs(lam[k].imag))


def column(task):
    """Rightmost roots at one speed and all caster lengths: (V, [λ per l])."""
    p, V, ls, N = task
    cheb = chebyshev(N)
    return [rightmost_root(p, V, l, N, cheb) for l in ls]
