"""First-order semi-discretisation of a linear DDE with a distributed delay.

The system (generic, no shimmy physics):

    y' = A y + b [∫_0^τ w(θ) (c · y(t - θ)) dθ + w_τ c · y(t - τ)],   y ∈ R^d,

following Insperger & Stépán: with step h = τ / r the delayed integral becomes a sum over
the lagged samples u_{i-j} = c · y_{i-j} with hat-function weights (exact for the kernel,
second order in h for u). The lag-0 weight multiplies the present state and is kept in the
exactly integrated part (A + c0 b cᵀ); the other lagged samples enter as piecewise-linear
functions of time over each step, and the step is integrated exactly. The result is the
one-step map Y_{i+1} = Φ Y_i on Y_i = (y_i, u_{i-1}, ..., u_{i-r}); its eigenvalues z give
characteristic exponents λ = ln z / h.  Errors are O(h²). A point delay w_τ at the memory's
end (a model whose delayed input also samples c·y at t - τ) is a Dirac in the kernel at θ = τ:
it adds w_τ to the last hat weight, and its input is interpolated over each step as the
others are.
"""

from __future__ import annotations

import numpy as np

from ..kernel_cache import compiled

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)


def hat_weights(kernel, delay: float, steps: int) -> np.ndarray:
    """c_j = ∫_0^τ w(θ) φ_j(θ) dθ, j = 0..r, with φ_j the hat function at θ = j h.

    kernel: a callable w(θ) (four-point Gauss-Legendre per sub-interval: exact for kernels
    of degree ≤ 6), or the coefficients (w0, w1) of a linear kernel w0 + w1 θ (closed form),
    or (w0, w1, w_τ) with a point delay w_τ at θ = τ.
    """
    h = delay / steps
    if not callable(kernel):
        return compiled("chart").linear_hat_weights(*_linear_kernel(kernel), float(delay), int(steps))
    left = np.arange(steps) * h
    s = 0.5 * (_GAUSS_X + 1.0)  # nodes on [0, 1]
    theta = left[:, None] + h * s[None, :]
    wk = kernel(theta) * (0.5 * h * _GAUSS_W)[None, :]
    c = np.zeros(steps + 1)
    c[:-1] += (wk * (1.0 - s)).sum(axis=1)
    c[1:] += (wk * s).sum(axis=1)
    return c


def _linear_kernel(kernel):
    """(w0, w1, w_τ) of a linear kernel given as (w0, w1) or (w0, w1, w_τ)."""
    w0, w1, *end = (float(v) for v in kernel)
    return w0, w1, (end[0] if end else 0.0)


def _step_blocks(As: np.ndarray, b: np.ndarray, c: np.ndarray, w0: np.ndarray, h):
    """(P, g_start, g_end) stacked over systems: the exact step y(h) = P y(0) + g_start α +
    g_end β of y' = (A + w_0 b cᵀ) y + b u for the input u(s) = α (1 - s/h) + β s/h. As
    (n, d, d), w0 (n,) the lag-0 hat weights, h a step or one per system
    (`characteristic_kernels.step_blocks`, compiled)."""
    n = As.shape[0]
    h = np.ascontiguousarray(np.broadcast_to(np.asarray(h, dtype=float), (n,)))
    return compiled("chart").step_blocks(np.ascontiguousarray(As, dtype=float), b, c, np.ascontiguousarray(w0, dtype=float), h)


def _blocks(A, b, c, kernel, delay, steps):
    A, b, c = (np.asarray(v, dtype=float) for v in (A, b, c))
    if not callable(kernel):  # a linear kernel: weights and blocks in one compiled call
        w, P, g_start, g_end = compiled("chart").linear_blocks(A, b, c, *_linear_kernel(kernel), float(delay), int(steps))
        return c, w, P, g_start, g_end
    w = hat_weights(kernel, delay, steps)
    P, g_start, g_end = _step_blocks(A[None], b, c, w[:1], delay / steps)
    return c, w, P[0], g_start[0], g_end[0]


def reduced_characteristics(As, b, c, kernels, delay: float, steps) -> list:
    """The `ReducedCharacteristic` of each of a stack of systems that share b, c and the delay,
    with steps[i] steps per delay for system i (their step blocks in one compiled call)."""
    As, b, c = (np.asarray(v, dtype=float) for v in (As, b, c))
    steps = np.asarray(steps, dtype=int)
    ws = [hat_weights(k, delay, int(r)) for k, r in zip(kernels, steps, strict=True)]
    h = delay / steps
    P, g_start, g_end = _step_blocks(As, b, c, np.array([w[0] for w in ws]), h)
    return [ReducedCharacteristic.from_blocks(c, w, *blocks, hi) for w, *blocks, hi in zip(ws, P, g_start, g_end, h, strict=True)]


def one_step_map(A, b, c, kernel, delay: float, steps: int) -> np.ndarray:
    """The (d + r) × (d + r) matrix Φ of the semi-discretised system, h = delay / steps."""
    return one_step_maps(np.asarray(A, dtype=float)[None], b, c, [kernel], delay, steps)[0]


def one_step_maps(As, b, c, kernels, delay: float, steps: int) -> np.ndarray:
    """The maps Φ of a stack of systems that share b, c, the delay and the steps: As (n, d, d),
    kernels n kernels (as `hat_weights` takes them); (n, d + r, d + r)."""
    As, b, c = (np.asarray(v, dtype=float) for v in (As, b, c))
    n, d, r = As.shape[0], As.shape[1], steps
    w = np.stack([hat_weights(k, delay, steps) for k in kernels])  # (n, r + 1)
    P, g_start, g_end = _step_blocks(As, b, c, w[:, 0], delay / steps)
    # Delayed input over step i: (1 - s/h) Σ_{j≥1} w_j u_{i-j} + (s/h) Σ_{j≥1} w_j u_{i+1-j}:
    # over the history (u_{i-1}, ..., u_{i-r}) the start coefficients are w_1..w_r, the end
    # ones w_2..w_r, 0 (u_{i+1-j} for j = 2..r is u_{i-1}..u_{i-r+1}).
    end = np.zeros((n, r))
    end[:, :-1] = w[:, 2:]
    Phi = np.zeros((n, d + r, d + r))
    Phi[:, :d, :d] = P + g_end[:, :, None] * (w[:, 1, None] * c)[:, None, :]  # j = 1 term of the end value is u_i = c·y_i
    Phi[:, :d, d:] = g_start[:, :, None] * w[:, None, 1:] + g_end[:, :, None] * end[:, None, :]
    Phi[:, d, :d] = c  # new u_i slot
    Phi[:, d + 1 :, d : d + r - 1] = np.eye(r - 1)  # shift the history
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
    """det(z I - Φ) / z^r, evaluated in O(r) without forming Φ (see `ReducedCharacteristic`).

    An eigenvector of Φ has the history u_{i-j} = z^{-j} c·y, which reduces the eigenproblem
    to det(z I - P - (g_start + z g_end) S(z) cᵀ) = 0 with S(z) = Σ_{j=1}^r w_j z^{-j}.
    """
    return complex(ReducedCharacteristic(A, b, c, kernel, delay, steps).value(z))


class ReducedCharacteristic:
    """c(z) = det(z I - P - (g_start + z g_end) S(z) cᵀ), S(z) = Σ_{j=1}^r w_j z^{-j}: the
    characteristic polynomial of the one-step map divided by z^r (O(r) to evaluate: two
    polynomials of degree d and a sum over the weights), with its derivative, compiled
    (`characteristic_kernels`). Built from the system, or from its blocks (`from_blocks`)."""

    def __init__(self, A, b, c, kernel, delay: float, steps: int):
        self._set(*_blocks(A, b, c, kernel, delay, steps), delay / steps)

    @classmethod
    def from_blocks(cls, c, w, P, g_start, g_end, h):
        chi = cls.__new__(cls)
        chi._set(c, w, P, g_start, g_end, h)
        return chi

    def _set(self, c, w, P, g_start, g_end, h):
        self.c, self.w, self.P, self.g_start, self.g_end = (
            np.ascontiguousarray(v, dtype=float) for v in (c, w, P, g_start, g_end)
        )
        self.r, self.d, self.h = self.w.size - 1, self.P.shape[0], float(h)
        self.polynomials = compiled("chart").reduced_polynomials(self.P, self.g_start, self.g_end, self.c)

    @property
    def blocks(self):
        """(p, g, w): c(z) = p(z - 1) - S(z) g(z - 1) (`characteristic_kernels`)."""
        return (*self.polynomials, self.w)

    def value(self, z: complex, derivative=False):
        f, df = compiled("chart").char_value(complex(z), *self.blocks)
        return (f, df) if derivative else f


def dominant_root(chi: ReducedCharacteristic, guesses, max_samples=20_000):
    """(dominant eigenvalue z of the one-step map, the roots found) by Newton on the reduced
    characteristic function from each guess (e.g. the leading roots at a neighbouring grid
    point, so that a switch of the leading mode is followed), the largest verified by the
    argument principle: no root lies outside the circle through it once it (and its
    conjugate) are divided out (`characteristic_kernels._roots_outside`: c sampled on the
    circle, refined where its argument turns by π/3 or more between samples). z is None where
    no root converges or the check fails (the caller then takes the dense eigenvalues)."""
    guesses = np.atleast_1d(np.asarray(guesses, dtype=complex))
    z, roots = compiled("chart").dominant_root(*chi.blocks, guesses, max_samples)
    return (None if np.isnan(z) else z), [complex(w) for w in roots]
