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

    kernel: a callable w(θ) (four-point Gauss-Legendre per sub-interval: exact for kernels
    of degree ≤ 6), or the coefficients (w0, w1) of a linear kernel w0 + w1 θ (closed form).
    """
    h = delay / steps
    if not callable(kernel):
        w0, w1 = kernel
        j = np.arange(steps + 1, dtype=float)
        area, moment = np.full(steps + 1, h), j * h * h  # ∫ φ_j, ∫ θ φ_j of the interior hats
        area[[0, -1]] = h / 2
        moment[0], moment[-1] = h * h / 6, h * h * ((steps - 1) / 2 + 1 / 3)
        return w0 * area + w1 * moment
    left = np.arange(steps) * h
    s = 0.5 * (_GAUSS_X + 1.0)  # nodes on [0, 1]
    theta = left[:, None] + h * s[None, :]
    wk = kernel(theta) * (0.5 * h * _GAUSS_W)[None, :]
    c = np.zeros(steps + 1)
    c[:-1] += (wk * (1.0 - s)).sum(axis=1)
    c[1:] += (wk * s).sum(axis=1)
    return c


def _step_blocks(As: np.ndarray, b: np.ndarray, c: np.ndarray, w: np.ndarray, h: float):
    """(P, g_start, g_end) stacked over systems: the exact step y(h) = P y(0) + g_start α +
    g_end β of y' = (A + w_0 b cᵀ) y + b u for the input u(s) = α (1 - s/h) + β s/h. As
    (n, d, d), w (n, r + 1) the hat weights; one batched matrix exponential."""
    n, d = As.shape[:2]
    M = np.zeros((n, d + 2, d + 2))
    M[:, :d, :d] = (As + w[:, 0, None, None] * np.outer(b, c)) * h
    M[:, :d, d] = b * h
    M[:, d, d + 1] = 1.0
    E = expm(M)
    g_end = E[:, :d, d + 1]
    return E[:, :d, :d], E[:, :d, d] - g_end, g_end


def _blocks(A, b, c, kernel, delay, steps):
    A, b, c = (np.asarray(v, dtype=float) for v in (A, b, c))
    w = hat_weights(kernel, delay, steps)
    P, g_start, g_end = _step_blocks(A[None], b, c, w[None], delay / steps)
    return c, w, P[0], g_start[0], g_end[0]


def one_step_map(A, b, c, kernel, delay: float, steps: int) -> np.ndarray:
    """The (d + r) × (d + r) matrix Φ of the semi-discretised system, h = delay / steps."""
    return one_step_maps(np.asarray(A, dtype=float)[None], b, c, [kernel], delay, steps)[0]


def one_step_maps(As, b, c, kernels, delay: float, steps: int) -> np.ndarray:
    """The maps Φ of a stack of systems that share b, c, the delay and the steps: As (n, d, d),
    kernels n kernels (as `hat_weights` takes them); (n, d + r, d + r)."""
    As, b, c = (np.asarray(v, dtype=float) for v in (As, b, c))
    n, d, r = As.shape[0], As.shape[1], steps
    w = np.stack([hat_weights(k, delay, steps) for k in kernels])  # (n, r + 1)
    P, g_start, g_end = _step_blocks(As, b, c, w, delay / steps)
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


def inverse_powers(z, r: int) -> np.ndarray:
    """z^-1, ..., z^-r (along a last axis of length r, for a scalar or an array z) by a running
    product: 20 times cheaper than a complex power per element, with a relative error of about
    r times the rounding unit."""
    z = np.asarray(z, dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # z = 0 or huge powers: inf/nan, refused by the callers
        inv = np.broadcast_to((1.0 / z)[..., None], (*z.shape, r))
        return np.cumprod(inv, axis=-1)


def characteristic_value(A, b, c, kernel, delay: float, steps: int, z) -> complex:
    """det(z I - Φ) / z^r, evaluated in O(r) without forming Φ (see `ReducedCharacteristic`).

    An eigenvector of Φ has the history u_{i-j} = z^{-j} c·y, which reduces the eigenproblem
    to det(z I - P - (g_start + z g_end) S(z) cᵀ) = 0 with S(z) = Σ_{j=1}^r w_j z^{-j}.
    """
    return complex(ReducedCharacteristic(A, b, c, kernel, delay, steps).value(z))


class ReducedCharacteristic:
    """c(z) = det(z I - P - (g_start + z g_end) S(z) cᵀ), S(z) = Σ_{j=1}^r w_j z^{-j}: the
    characteristic polynomial of the one-step map divided by z^r (a d × d determinant, O(r) to
    evaluate), with its derivative, and its values on a whole circle by one FFT. Written out
    for d = 2 (the caster), so that one evaluation is a handful of operations."""

    def __init__(self, A, b, c, kernel, delay: float, steps: int):
        self.c, self.w, self.P, self.g_start, self.g_end = _blocks(A, b, c, kernel, delay, steps)
        self.r, self.d = steps, self.P.shape[0]
        if self.d != 2:
            raise ValueError("ReducedCharacteristic is written for d = 2")
        self.h = delay / steps
        self._j = np.arange(1, steps + 1)
        self._wj = self.w[1:] * self._j

    def _det(self, z, S):
        """det(z I - P - G cᵀ), G = (g_start + z g_end) S, for scalars or arrays z, S."""
        (p00, p01), (p10, p11) = self.P
        c0, c1 = self.c
        G0 = (self.g_start[0] + z * self.g_end[0]) * S
        G1 = (self.g_start[1] + z * self.g_end[1]) * S
        return (z - p00 - G0 * c0) * (z - p11 - G1 * c1) - (p01 + G0 * c1) * (p10 + G1 * c0)

    def value(self, z: complex, derivative=False):
        z = complex(z)
        q = inverse_powers(z, self.r)
        S = complex(self.w[1:] @ q)
        if not derivative:
            return self._det(z, S)
        dS = complex(-(self._wj @ q) / z)
        (p00, p01), (p10, p11) = self.P
        c0, c1 = self.c
        gs0, gs1 = self.g_start
        ge0, ge1 = self.g_end
        G0, G1 = (gs0 + z * ge0) * S, (gs1 + z * ge1) * S
        dG0, dG1 = ge0 * S + (gs0 + z * ge0) * dS, ge1 * S + (gs1 + z * ge1) * dS
        a, d = z - p00 - G0 * c0, z - p11 - G1 * c1
        b, e = p01 + G0 * c1, p10 + G1 * c0
        ddet = (1 - dG0 * c0) * d + a * (1 - dG1 * c1) - dG0 * c1 * e - b * dG1 * c0
        return a * d - b * e, ddet

    def on_circle(self, radius: float, samples: int) -> tuple[np.ndarray, np.ndarray]:
        """(z_m, c(z_m)) at z_m = radius · e^{2πi m / samples}; samples > r (S by FFT)."""
        a = np.zeros(samples, dtype=complex)
        a[1 : self.r + 1] = self.w[1:] * radius ** (-self._j.astype(float))
        S = np.fft.fft(a)  # Σ_j a_j e^{-2πi j m / samples} = S(z_m)
        z = radius * np.exp(2j * np.pi * np.arange(samples) / samples)
        return z, self._det(z, S)


def newton_root(chi: ReducedCharacteristic, guess: complex, tol=1e-14, max_iter=30):
    """A root z of the reduced characteristic function by Newton from `guess`; None if it fails."""
    z = complex(guess)
    for _ in range(max_iter):
        with np.errstate(over="ignore", invalid="ignore"):  # a wild iterate near 0: refused below
            f, df = chi.value(z, derivative=True)
        if df == 0 or not np.isfinite(df):
            return None
        step = f / df
        z -= step
        if not np.isfinite(z) or z == 0:
            return None
        if abs(step) <= tol * abs(z):
            return complex(z.real, 0.0) if abs(z.imag) <= 1e-12 * abs(z) else z
    return None


def dominant_root(chi: ReducedCharacteristic, guesses, max_samples=20_000):
    """(dominant eigenvalue z of the one-step map, the roots found) by Newton on the reduced
    characteristic function from each guess (e.g. the leading roots at a neighbouring grid
    point, so that a switch of the leading mode is followed), the largest verified by the
    argument principle: no root lies outside the circle through it once it (and its
    conjugate) are divided out. z is None where no root converges or the check fails (the
    caller then takes the dense eigenvalues)."""
    roots = []
    for guess in np.atleast_1d(guesses):
        z = newton_root(chi, guess)
        if z is not None and all(abs(z - w) > 1e-9 * abs(z) and abs(z - w.conjugate()) > 1e-9 * abs(z) for w in roots):
            roots.append(z)
    for _ in range(3):  # a root outside the circle: Newton from where |c| dips on it, then check again
        if not roots:
            return None, roots
        z = max(roots, key=abs)
        known = [z] if z.imag == 0 else [z, z.conjugate()]
        outside, dips = _roots_outside(chi, abs(z) * (1 + 1e-7), known, max_samples)
        if outside == 0:
            return z, roots
        if outside is None:
            return None, roots
        for guess in dips:
            w = newton_root(chi, guess)
            if w is not None and abs(w) > abs(z) and all(abs(w - v) > 1e-9 * abs(w) for v in roots):
                roots.append(w)
    return None, roots


def _roots_outside(chi: ReducedCharacteristic, radius: float, known, max_samples: int):
    """(number of eigenvalues of the map outside |z| = radius, the `known` ones divided out;
    guesses for them: points just outside the circle where |c| dips) by the argument principle:
    c sampled on the circle, the samples refined only where the argument turns by π/3 or more
    between neighbours. The number is None if that needs more than max_samples."""

    def deflated(z, values):
        div = z - known[0] if len(known) == 1 else (z - known[0]) * (z - known[1])
        return values / div

    m = 1 << max(8, int(np.ceil(np.log2(2 * (chi.r + chi.d)))))
    theta = 2 * np.pi * np.arange(m) / m
    zs, values = chi.on_circle(radius, m)
    g = deflated(zs, values)
    while True:
        if not np.all(np.isfinite(g)) or np.any(g == 0):
            return None, []
        turns = np.angle(np.roll(g, -1) / g)
        bad = np.flatnonzero(np.abs(turns) >= np.pi / 3)
        if bad.size == 0:
            winding = int(round(turns.sum() / (2 * np.pi)))
            # zeros of det(zI - Φ) outside the circle: d - winding(c) (the r poles at 0 of c cancel)
            outside = chi.d - (winding + len(known))
            if outside == 0:
                return 0, []
            a = np.abs(g)
            dips = np.flatnonzero((a <= np.roll(a, 1)) & (a <= np.roll(a, -1)))
            dips = dips[np.argsort(a[dips])][: 2 * outside + 2]
            return outside, list(radius * (1 + 1e-3) * np.exp(1j * theta[dips]))
        if theta.size + bad.size > max_samples:
            return None, []
        nxt = np.where(bad + 1 < theta.size, theta[(bad + 1) % theta.size], 2 * np.pi)
        mid = 0.5 * (theta[bad] + nxt)
        zm = radius * np.exp(1j * mid)
        q = inverse_powers(zm, chi.r)
        gm = deflated(zm, chi._det(zm, q @ chi.w[1:]))
        order = np.argsort(np.concatenate([theta, mid]))
        theta = np.concatenate([theta, mid])[order]
        g = np.concatenate([g, gm])[order]
