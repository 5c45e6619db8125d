"""First-order semi-discretisation of a linear DDE with a distributed delay.

The system (generic, no shimmy physics):

    y' = A y + b ∫_0^τ w(θ) (c · y(t - θ)) dθ,   y ∈ R^d,

following Insperger & Stépán: with step h = τ / r the delayed integral becomes a sum over
the lagged samples u_{i-j} = c · y_{i-j} with hat-function weights (exact for the kernel,
second order in h for u). The lag-0 weight multiplies the present state and is kept in the
exactly integrated part (A + c0 b cᵀ); the other lagged samples enter as piecewise-linear
functions of time over each step, and the step is integrated exactly. The result is the
one-step map Y_{i+1} = Φ Y_i on Y_i = (y_i, u_{i-1}, ..., u_{i-r}); its eigenvalues z give
characteristic exponents λ = ln z / h.  Errors are O(h²).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)


def hat_weights(kernel, delay: float, steps: int) -> np.ndarray:
    """c_j = ∫_0^τ w(θ) φ_j(θ) dθ, j = 0..r, with φ_j the hat function at θ = j h.

    Four-point Gauss-Legendre per sub-interval: exact for kernels of degree ≤ 6.
    """
    h = delay / steps
    left = np.arange(steps) * h
    s = 0.5 * (_GAUSS_X + 1.0)  # nodes on [0, 1]
    theta = left[:, None] + h * s[None, :]
    wk = kernel(theta) * (0.5 * h * _GAUSS_W)[None, :]
    c = np.zeros(steps + 1)
    c[:-1] += (wk * (1.0 - s)).sum(axis=1)
    c[1:] += (wk * s).sum(axis=1)
    return c


def step_matrices(A: np.ndarray, b: np.ndarray, h: float):
    """(P, g0, g1): exact step y(h) = P y(0) + g0 α + g1 β for the input u(s) = α (1 - s/h) + β s/h."""
    d = A.shape[0]
    M = np.zeros((d + 2, d + 2))
    M[:d, :d] = A * h
    M[:d, d] = b * h
    M[d, d + 1] = 1.0
    E = expm(M)
    gamma_const, gamma_ramp = E[:d, d], E[:d, d + 1]
    return E[:d, :d], gamma_const - gamma_ramp, gamma_ramp


def _blocks(A, b, c, kernel, delay, steps):
    A, b, c = (np.asarray(v, dtype=float) for v in (A, b, c))
    w = hat_weights(kernel, delay, steps)
    P, g_start, g_end = step_matrices(A + w[0] * np.outer(b, c), b, delay / steps)
    return c, w, P, g_start, g_end


def one_step_map(A, b, c, kernel, delay: float, steps: int) -> np.ndarray:
    """The (d + r) × (d + r) matrix Φ of the semi-discretised system, h = delay / steps."""
    c, w, P, g_start, g_end = _blocks(A, b, c, kernel, delay, steps)
    d, r = P.shape[0], steps
    # Delayed input over step i: (1 - s/h) Σ_{j≥1} w_j u_{i-j} + (s/h) Σ_{j≥1} w_j u_{i+1-j}.
    start = w[1:]  # coefficients of (u_{i-1}, ..., u_{i-r})
    end = np.zeros(r)
    end[:-1] = w[2:]  # u_{i+1-j} for j = 2..r is u_{i-1}..u_{i-r+1}
    Phi = np.zeros((d + r, d + r))
    Phi[:d, :d] = P + np.outer(g_end, w[1] * c)  # j = 1 term of the end value is u_i = c·y_i
    Phi[:d, d:] = np.outer(g_start, start) + np.outer(g_end, end)
    Phi[d, :d] = c  # new u_{i} slot
    Phi[d + 1 :, d : d + r - 1] = np.eye(r - 1)  # shift the history
    return Phi


def rightmost_exponent(Phi: np.ndarray, h):
    """(spectral radius, λ) of the dominant eigenvalue z of Φ, λ = ln z / h with Im λ ≥ 0.

    Φ may be a stack (..., n, n) of maps (h broadcast against it): then arrays.
    """
    z = np.linalg.eigvals(Phi)
    zk = np.take_along_axis(z, np.argmax(np.abs(z), axis=-1)[..., None], axis=-1)[..., 0]
    lam = np.log(np.abs(zk)) / h + 1j * np.abs(np.angle(zk)) / h
    if np.ndim(zk) == 0:
        return float(abs(zk)), complex(lam)
    return np.abs(zk), lam


def characteristic_value(A, b, c, kernel, delay: float, steps: int, z) -> complex:
    """det(z I - Φ) / z^r, evaluated in O(r) without forming Φ.

    An eigenvector of Φ has the history u_{i-j} = z^{-j} c·y, which reduces the eigenproblem
    to det(z I - P - (g_start + z g_end) S(z) cᵀ) = 0 with S(z) = Σ_{j=1}^r w_j z^{-j}.
    """
    c, w, P, g_start, g_end = _blocks(A, b, c, kernel, delay, steps)
    z = complex(z)
    S = np.dot(w[1:], np.power(z, -np.arange(1, steps + 1)))  # Σ_j w_j z^{-j}
    M = z * np.eye(P.shape[0]) - P - np.outer((g_start + z * g_end) * S, c)
    return complex(np.linalg.det(M))
