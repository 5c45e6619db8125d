"""Newton's method: the one solver every stage uses (generic, no physics).

`newton(residual, jacobian, x0, options)` solves F(x) = 0 for x ∈ R^n, F: R^n → R^m (m < n:
the minimum-norm correction, e.g. a start point on a curve). It returns a `NewtonResult`. A
residual or Jacobian evaluated outside its problem's domain raises `Inadmissible`: the solve
counts as failed. `solve_complex` adapts one complex equation in two real unknowns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class Inadmissible(ValueError):
    """Raised by a zero problem evaluated outside its domain (a wild Newton iterate): the
    Newton solve fails (and continuation halves its step)."""


@dataclass(frozen=True)
class NewtonOptions:
    """Converged when max|F(x)| ≤ tol and max|Δx| ≤ step_tol · max(1, max|x|).

    tol = inf checks the step only; step_tol = None sets it to 1000 tol. stall: give up
    once max|F| has not halved in that many iterations in a row (None: never), where Newton
    cycles between the pieces of a non-smooth problem that has no solution nearby. reuse: the
    iterations one Jacobian (its LU) serves (a chord method; 1: Newton), formed afresh as soon
    as a step fails to halve max|F|: where a Jacobian costs many residuals and the start is
    close, more iterations for fewer Jacobians.
    """

    tol: float = 1e-9
    max_iter: int = 12
    step_tol: float | None = None
    stall: int | None = None
    reuse: int = 1

    def __post_init__(self):
        if not self.tol > 0:
            raise ValueError(f"NewtonOptions: tol = {self.tol!r} must be positive")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ValueError(f"NewtonOptions: max_iter = {self.max_iter!r} must be a positive integer")
        if self.step_tol is not None and not self.step_tol > 0:
            raise ValueError(f"NewtonOptions: step_tol = {self.step_tol!r} must be positive")
        if self.stall is not None and not (isinstance(self.stall, int) and self.stall >= 1):
            raise ValueError(f"NewtonOptions: stall = {self.stall!r} must be a positive integer")
        if not (isinstance(self.reuse, int) and self.reuse >= 1):
            raise ValueError(f"NewtonOptions: reuse = {self.reuse!r} must be a positive integer")

    @property
    def effective_step_tol(self) -> float:
        return 1e3 * self.tol if self.step_tol is None else self.step_tol


@dataclass
class NewtonResult:
    x: np.ndarray
    iterations: int
    residual: float  # max|F(x)|; inf after a failure
    converged: bool
    jacobian: np.ndarray | None  # the last Jacobian formed (one step before x: good for a tangent)


def fd_jacobian(F, x, rel_step=1e-7):
    """Dense forward-difference Jacobian of F at x (the reference method)."""
    f0 = F(x)
    J = np.empty((f0.size, x.size))
    for k in range(x.size):
        h = rel_step * max(1.0, abs(x[k]))
        dx = np.zeros_like(x)
        dx[k] = h
        J[:, k] = (F(x + dx) - f0) / h
    return J


def newton(residual, jacobian, x0, options: NewtonOptions | None = None) -> NewtonResult:
    """Newton on residual(x) = 0 from x0; jacobian(x) is ∂F/∂x (None: forward differences)."""
    o = options or NewtonOptions()
    jacobian = jacobian or (lambda x: fd_jacobian(residual, x))
    x = np.array(x0, dtype=float)
    J, lu, served = None, None, o.reuse
    try:
        f = residual(x)
        res = float(np.max(np.abs(f)))
        best, since = res, 0
        for it in range(1, o.max_iter + 1):
            if served >= o.reuse:
                J, lu, served = jacobian(x), None, 0
            try:
                if J.shape[0] != J.shape[1]:
                    dx = np.linalg.lstsq(J, -f, rcond=None)[0]
                elif o.reuse == 1:
                    dx = np.linalg.solve(J, -f)
                else:
                    lu = lu or _lu_factor(J)
                    dx = _lu_solve(lu, -f)
            except np.linalg.LinAlgError:
                return NewtonResult(x, it, math.inf, False, J)
            served += 1
            x = x + dx
            if not np.all(np.isfinite(x)):
                return NewtonResult(x, it, math.inf, False, J)
            previous = res
            f = residual(x)
            res = float(np.max(np.abs(f)))
            if res <= o.tol and np.max(np.abs(dx)) < o.effective_step_tol * max(1.0, np.max(np.abs(x))):
                return NewtonResult(x, it, res, True, J)
            if res > 0.5 * previous:
                served = o.reuse  # the old Jacobian no longer contracts: a fresh one
            best, since = (res, 0) if res <= 0.5 * best else (best, since + 1)
            if o.stall is not None and since >= o.stall:
                return NewtonResult(x, it, res, False, J)
        return NewtonResult(x, o.max_iter, float(np.max(np.abs(f))), False, J)
    except Inadmissible:
        return NewtonResult(np.array(x0, dtype=float), o.max_iter, math.inf, False, J)


def _lu_factor(J):
    import scipy.linalg

    lu, piv = scipy.linalg.lu_factor(J, check_finite=False)
    if not np.all(np.isfinite(lu)) or np.any(np.diag(lu) == 0):
        raise np.linalg.LinAlgError("singular Jacobian")
    return lu, piv


def _lu_solve(lu, b):
    import scipy.linalg

    return scipy.linalg.lu_solve(lu, b, check_finite=False)


def solve_complex(residual, x0, jacobian=None, options: NewtonOptions | None = None, positive=True, rel_step=1e-7):
    """Solve one complex equation residual(x) = 0 for x ∈ R² (both components positive
    unless positive=False).

    jacobian(x) returns (∂R/∂x0, ∂R/∂x1), complex; by default forward differences with steps
    relative to |x_k|. Returns the solution as a tuple, or None if Newton fails (or leaves x > 0).
    Default options: converged on the step alone (relative 1e-12), at most 40 iterations.
    """
    o = options or NewtonOptions(tol=math.inf, step_tol=1e-12, max_iter=40)
    last = {}

    def real_residual(x):
        if positive and np.any(x <= 0):
            raise Inadmissible(f"x = {x} must be positive")
        r = last[tuple(x)] = complex(residual(x))
        return np.array([r.real, r.imag])

    def real_jacobian(x):
        if jacobian is not None:
            cols = [complex(v) for v in jacobian(x)]
        else:
            r = last.get(tuple(x))
            r = complex(residual(x)) if r is None else r
            cols = []
            for k in range(2):
                e = np.zeros(2)
                e[k] = rel_step * max(abs(x[k]), 1e-8)
                cols.append((complex(residual(x + e)) - r) / e[k])
        last.clear()
        return np.array([[cols[0].real, cols[1].real], [cols[0].imag, cols[1].imag]])

    result = newton(real_residual, real_jacobian, x0, o)
    return tuple(float(v) for v in result.x) if result.converged else None
