"""Newton's method for one complex equation in two real unknowns (generic, no physics)."""

from __future__ import annotations

import numpy as np


def newton_complex(residual, x0, jacobian=None, tol=1e-12, max_iter=40, rel_step=1e-7):
    """Solve residual(x) = 0 (complex) for x ∈ R² (both components positive) by Newton.

    jacobian(x) returns (∂R/∂x0, ∂R/∂x1), complex; by default forward differences.
    Returns the solution as a tuple, or None if Newton fails or leaves x > 0.
    """
    x = np.array(x0, dtype=float)
    for _ in range(max_iter):
        r = complex(residual(x))
        if jacobian is None:
            cols = []
            for k in range(2):
                e = np.zeros(2)
                e[k] = rel_step * max(abs(x[k]), 1e-8)
                cols.append((complex(residual(x + e)) - r) / e[k])
        else:
            cols = [complex(v) for v in jacobian(x)]
        jac = np.array([[cols[0].real, cols[1].real], [cols[0].imag, cols[1].imag]])
        try:
            dx = np.linalg.solve(jac, [-r.real, -r.imag])
        except np.linalg.LinAlgError:
            return None
        x = x + dx
        if not np.all(np.isfinite(x)) or np.any(x <= 0):
            return None
        if np.all(np.abs(dx) <= tol * np.abs(x)):
            return tuple(float(v) for v in x)
    return None
