"""Derivatives of the fit's model predictions in the free parameters from the solved orbits
(implicit function theorem), not by solving the model again at shifted parameters.

At a solution of the collocation problem F(u; V, θ) = 0 (`model.orbit.OrbitProblem`), a change
dθ moves the solution by du = -F_u⁻¹ F_θ dθ. F_θ, the residual's change at a fixed orbit, is a
central difference of F in θ (residual evaluations only: no Newton, no section).
- An amplitude at a measured (l, V): ψ_max of u + du (`fit.peak_amplitude`, linearised).
- A smooth fold in V: the least V over the cycles parametrised by A = Ω(0) (`kink_folds.
  fold_on_line`); at its minimum dV/dθ is the change of V at fixed A (envelope theorem), from the
  bordered system [F_u F_V; e_0ᵀ 0]. That system also gives the slope dV/dA, about zero at a
  smooth minimum and not at a corner: the test of which kind of fold it is.
- A fold at a kink (the branch turns where a second sliding zone is born, `kink_folds`): the fold
  is the solution of F = 0 with the kink condition h = 0, and dV/dθ comes from [F_u F_V; h_u h_V]
  with h_θ by central differences too. F is non-smooth across h = 0 (a tip meets the sliding
  limit), so near the kink the steps in θ stay on the side of the fold cycle (`one_sided_steps`).
Units: those of the parameters; V [m/s], ψ [rad].
"""

from __future__ import annotations

import numpy as np

REL_STEP = 1e-6  # central-difference step in θ of a residual at a fixed orbit, relative to the parameter's size


def residual_sensitivity(problem_at, x, steps, sides=None) -> np.ndarray:
    """∂r/∂x (len(r), len(x)) by differences of problem_at(x) -> r (a residual at a fixed
    orbit): central at x ± steps_j e_j, or one-sided towards sides_j (±1) where sides_j ≠ 0."""
    cols = []
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = steps[j]
        side = 0.0 if sides is None else float(sides[j])
        if side:
            cols.append((problem_at(x + side * e) - problem_at(x)) / (side * steps[j]))
        else:
            cols.append((problem_at(x + e) - problem_at(x - e)) / (2 * steps[j]))
    return np.column_stack(cols)


ON_THE_KINK = 1e-9  # |h| below this: the fold cycle is on the kink surface itself (solved there)


def one_sided_steps(steps, h, h_theta) -> tuple[np.ndarray, np.ndarray]:
    """(steps, sides) for the change of F in θ at a fold cycle with kink margin h (∂h/∂θ =
    h_theta): F is non-smooth across h = 0, and its change must be that of the side whose
    Jacobian F_u is used (a difference across the kink mixes the sides' slopes). Off the
    surface, central differences with steps short enough that h keeps its sign; on it (a
    cycle solved there), one-sided differences in the direction that keeps h's sign."""
    steps = np.asarray(steps, float)
    h_theta = np.asarray(h_theta, float)
    if abs(h) < ON_THE_KINK:
        side_of_h = 1.0 if h > 0 else -1.0
        return steps, side_of_h * np.sign(h_theta)
    with np.errstate(divide="ignore"):
        limit = np.where(h_theta != 0, 0.5 * abs(h) / np.abs(h_theta), np.inf)
    return np.maximum(np.minimum(steps, limit), 1e-9 * steps), np.zeros(steps.size)


def amplitude_sensitivity(orbit, u, V, F_theta, peak) -> tuple[np.ndarray, np.ndarray]:
    """(d peak(u)/dθ (n), du/dθ (len(u), n)) of the cycle u at fixed V: du = -F_u⁻¹ F_θ, and
    peak's derivative along each du by a central difference small enough that the peak's mesh
    node does not change."""
    F_u = orbit.jacobian(u, V)[0]
    du = -np.linalg.solve(F_u, F_theta)
    size = max(orbit.amplitude(u), 1e-12)
    out = np.empty(du.shape[1])
    for j in range(du.shape[1]):
        norm = float(np.max(np.abs(du[:, j])))
        if norm == 0.0:
            out[j] = 0.0
            continue
        eps = 1e-6 * size / norm
        out[j] = (peak(orbit, u + eps * du[:, j]) - peak(orbit, u - eps * du[:, j])) / (2 * eps)
    return out, du


def smooth_fold_sensitivity(orbit, u, V, F_theta) -> tuple[np.ndarray, float]:
    """(dV/dθ (n), dV/dA) at a smooth fold of the cycles in V: the change of V at fixed
    A = Ω(0) = u[0] (the bordered system [F_u F_V; e_0ᵀ 0]), and the slope of V in A there
    (about zero at a smooth minimum; of either sign at a corner, the side's)."""
    F_u, F_V = orbit.jacobian(u, V)
    n = u.size
    J = np.zeros((n + 1, n + 1))
    J[:n, :n], J[:n, n], J[n, 0] = F_u, F_V, 1.0
    rhs = np.zeros((n + 1, F_theta.shape[1] + 1))
    rhs[:n, :-1], rhs[n, -1] = F_theta, -1.0
    d = -np.linalg.solve(J, rhs)[-1]
    return d[:-1], float(d[-1])


def kink_fold_sensitivity(orbit, u, V, F_theta, h_gradient, h_theta) -> np.ndarray:
    """dV/dθ (n) at a fold at a kink: of the solution of F = 0, h = 0 in (u, V), h_gradient
    ∂h/∂(u, V), h_theta ∂h/∂θ (n)."""
    F_u, F_V = orbit.jacobian(u, V)
    J = np.vstack([np.column_stack([F_u, F_V]), h_gradient])
    rhs = np.vstack([F_theta, np.asarray(h_theta, float)[None, :]])
    return -np.linalg.solve(J, rhs)[-1]


def restrict(f, x_base, idx):
    """f as a function of x[idx] alone (the rest held at x_base), with its `jac` restricted to
    those columns where f has one (`fit.Residuals`)."""
    idx = np.asarray(idx, dtype=int)

    def full(y):
        x = np.array(x_base, dtype=float)
        x[idx] = y
        return x

    def g(y):
        return f(full(y))

    if hasattr(f, "jac"):
        g.jac = lambda y: f.jac(full(y))[:, idx]
    return g


def jac_option(f):
    """least_squares' jac argument for f: its own Jacobian where it has one, else differences."""
    return f.jac if hasattr(f, "jac") else "2-point"
