"""Pseudo-arclength continuation of F(x, p) = 0, F: R^{n+1} → R^n. Knows nothing of tyres.

Problem → options → algorithm → result, in the manner of BifurcationKit: the problem is any
object with `residual(x, p)`, `jacobian(x, p) -> (F_x, F_p)` and, optionally, `record(x, p)`
(a dict stored with every point) and `stop(x, p)` (end the branch, e.g. the amplitude back at
zero at a Hopf point). `continue_branch` predicts along the secant (the tangent at the first
step), corrects by Newton on F together with the arclength condition, adapts the step, and
records events: a fold (turning point in p), leaving the window, the stop condition, or the end
after repeated Newton failures. The `Branch` it returns says why it ended (`Status`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Protocol

import numpy as np

from .newton import Inadmissible, NewtonOptions, fd_jacobian, newton

__all__ = [
    "Branch",
    "BranchPoint",
    "ContinuationOptions",
    "ContinuationProblem",
    "FunctionProblem",
    "Inadmissible",
    "Status",
    "continue_branch",
    "tangent_at",
]


class ContinuationProblem(Protocol):
    def residual(self, x: np.ndarray, p: float) -> np.ndarray: ...

    def jacobian(self, x: np.ndarray, p: float) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class FunctionProblem:
    """A problem from one function F(u), u = (x, p): for toy problems and tests. jac(u) is the
    n × (n+1) Jacobian (None: forward differences)."""

    F: object
    jac: object = None

    def residual(self, x, p):
        return self.F(np.append(x, p))

    def jacobian(self, x, p):
        u = np.append(x, p)
        J = self.jac(u) if self.jac is not None else fd_jacobian(self.F, u)
        return J[:, :-1], J[:, -1]


@dataclass(frozen=True)
class ContinuationOptions:
    """Steps are arclengths in the scaled variables u / scale (scale: typical size of each
    component of (x, p); None: unscaled). The branch stays in p_min ≤ p ≤ p_max."""

    step: float = 0.01
    step_min: float = 1e-5
    step_max: float = 0.1
    max_points: int = 200
    p_min: float = -math.inf
    p_max: float = math.inf
    grow: float = 1.5  # step growth after an easy correction
    easy_iterations: int = 4
    scale: tuple[float, ...] | None = None
    newton: NewtonOptions = field(default_factory=lambda: NewtonOptions(tol=1e-9, max_iter=8))

    def __post_init__(self):
        if self.scale is not None:
            object.__setattr__(self, "scale", tuple(float(v) for v in np.asarray(self.scale, dtype=float).ravel()))
            if not all(v > 0 and math.isfinite(v) for v in self.scale):
                raise ValueError(f"ContinuationOptions: every scale must be positive and finite, got {self.scale}")
        if not 0 < self.step_min <= self.step <= self.step_max:
            raise ValueError(
                f"ContinuationOptions: need 0 < step_min ({self.step_min}) <= step ({self.step}) <= step_max ({self.step_max})"
            )
        if not (isinstance(self.max_points, int) and self.max_points >= 2):
            raise ValueError(f"ContinuationOptions: max_points = {self.max_points!r} must be an integer of at least 2")
        if not self.p_min < self.p_max:
            raise ValueError(f"ContinuationOptions: p_min = {self.p_min} must be below p_max = {self.p_max}")
        if not self.grow >= 1:
            raise ValueError(f"ContinuationOptions: grow = {self.grow} must be at least 1")


class Status(StrEnum):
    """Why a branch ended."""

    WINDOW = "window"  # left [p_min, p_max]
    STOPPED = "stopped"  # the problem's stop condition
    MAX_POINTS = "max_points"
    STEP_TOO_SMALL = "step_too_small"  # Newton failed at every step down to step_min
    START_FAILED = "start_failed"  # the first point did not converge


@dataclass
class BranchPoint:
    u: np.ndarray  # (x, p)
    kind: str  # start, regular, fold, stop, boundary, end
    newton_iterations: int
    residual: float
    data: dict = field(default_factory=dict)  # the problem's record(x, p)

    @property
    def x(self) -> np.ndarray:
        return self.u[:-1]

    @property
    def p(self) -> float:
        return float(self.u[-1])


@dataclass
class Branch:
    points: list[BranchPoint] = field(default_factory=list)
    status: Status = Status.MAX_POINTS
    message: str = ""

    @property
    def u(self) -> np.ndarray:
        return np.array([pt.u for pt in self.points])


def tangent_at(jac_u: np.ndarray, previous=None) -> np.ndarray:
    """Unit null vector of the n × (n+1) Jacobian, oriented along `previous`.

    With a previous direction: the bordered solve [J; previousᵀ] t = e_{n+1} (one LU);
    without, or if that is singular: the SVD.
    """
    if previous is not None:
        prev = np.asarray(previous, dtype=float)
        rhs = np.zeros(jac_u.shape[0] + 1)
        rhs[-1] = 1.0
        try:
            t = np.linalg.solve(np.vstack([jac_u, prev]), rhs)
            if np.all(np.isfinite(t)) and np.linalg.norm(t) > 0:
                return t / np.linalg.norm(t)
        except np.linalg.LinAlgError:
            pass
    _, _, vt = np.linalg.svd(jac_u)
    t = vt[-1]
    if previous is not None and t @ previous < 0:
        t = -t
    return t / np.linalg.norm(t)


@dataclass(frozen=True)
class _Scaled:
    """The problem in scaled variables v = u / scale: F(v) and its n × (n+1) Jacobian."""

    problem: object
    scale: np.ndarray

    def F(self, v):
        u = v * self.scale
        return self.problem.residual(u[:-1], u[-1])

    def jac(self, v):
        u = v * self.scale
        F_x, F_p = self.problem.jacobian(u[:-1], u[-1])
        return np.column_stack([F_x, F_p]) * self.scale[None, :]


def _corrector(curve: _Scaled, v, t, h, o: ContinuationOptions):
    """Newton from the predictor v + h t on the hyperplane normal to t: (v, its, res, ok, J_F).
    A correction that lands further from the predictor than the step itself has jumped to
    another branch: it counts as a failure (and the step is halved)."""
    v_pred = v + h * t

    def augmented(w):
        return np.append(curve.F(w), t @ (w - v_pred))

    def augmented_jac(w):
        return np.vstack([curve.jac(w), t])

    r = newton(augmented, augmented_jac, v_pred, o.newton)
    ok = r.converged and np.linalg.norm(r.x - v_pred) <= h
    J_F = None if r.jacobian is None else r.jacobian[:-1]
    return r.x, r.iterations, r.residual, ok, J_F


def _locate_fold(curve, v, t, h, t_p_end, o, iterations=12):
    """(v, its, res) between v (tangent t) and the step h where the p-component of the tangent
    vanishes, by the secant method on the step length, kept inside the bracket [h0, h1] where
    that component changes sign (bisection where the secant leaves it). None if a correction
    fails."""
    h0, g0, h1, g1 = 0.0, t[-1], h, t_p_end
    best = None
    for _ in range(iterations):
        hm = h1 - g1 * (h1 - h0) / (g1 - g0) if g1 != g0 else 0.5 * (h0 + h1)
        if not h0 + 1e-3 * (h1 - h0) < hm < h1 - 1e-3 * (h1 - h0):
            hm = 0.5 * (h0 + h1)
        vm, its, res, ok, Jm = _corrector(curve, v, t, hm, o)
        if not ok:
            return best
        gm = tangent_at(Jm, t)[-1]
        best = (vm, its, res)
        if abs(gm) < 1e-8:
            break
        if gm * g0 > 0:
            h0, g0 = hm, gm
        else:
            h1, g1 = hm, gm
    return best


def continue_branch(problem, x0, p0, direction, options: ContinuationOptions | None = None) -> Branch:
    """Follow the solution curve of problem.residual(x, p) = 0 through (x0, p0).

    direction: a vector (x, p) roughly along the branch (its sign picks the way to go).
    """
    o = options or ContinuationOptions()
    u0 = np.append(np.asarray(x0, dtype=float), p0)
    scale = np.asarray(o.scale, dtype=float) if o.scale is not None else np.ones(u0.size)
    curve = _Scaled(problem, scale)
    p_lo, p_hi = o.p_min / scale[-1], o.p_max / scale[-1]
    record = getattr(problem, "record", None)
    stop = getattr(problem, "stop", None)

    def point(v, kind, its, res):
        u = v * scale
        return BranchPoint(u, kind, its, res, record(u[:-1], u[-1]) if record else {})

    start = newton(curve.F, curve.jac, u0 / scale, o.newton)
    if not start.converged:
        return Branch(
            [point(start.x, "end", start.iterations, start.residual)], Status.START_FAILED, "the start point did not converge"
        )
    v = start.x
    branch = Branch([point(v, "start", start.iterations, start.residual)])
    t = tangent_at(curve.jac(v), np.asarray(direction, float) / scale)
    h = o.step
    for _ in range(o.max_points - 1):
        while True:
            v_new, its, res, ok, J_new = _corrector(curve, v, t, h, o)
            if ok:
                break
            h /= 2.0
            if h < o.step_min:
                branch.points[-1].kind = "end"
                branch.status = Status.STEP_TOO_SMALL
                branch.message = f"Newton failed below the smallest step at p = {v[-1] * scale[-1]:.6g}"
                return branch
        t_new = tangent_at(J_new, v_new - v)
        if t_new[-1] * t[-1] < 0:  # p turned: locate the fold between v and v_new
            fold = _locate_fold(curve, v, t, h, t_new[-1], o)
            if fold is not None:
                branch.points.append(point(fold[0], "fold", fold[1], fold[2]))
        if not (p_lo <= v_new[-1] <= p_hi):
            branch.points.append(point(v_new, "boundary", its, res))
            branch.status, branch.message = Status.WINDOW, f"left the window at p = {v_new[-1] * scale[-1]:.6g}"
            return branch
        u_new = v_new * scale
        if stop is not None and stop(u_new[:-1], u_new[-1]):
            branch.points.append(point(v_new, "stop", its, res))
            branch.status, branch.message = Status.STOPPED, "stop condition met"
            return branch
        branch.points.append(point(v_new, "regular", its, res))
        v, t = v_new, t_new
        if its <= o.easy_iterations:
            h = min(h * o.grow, o.step_max)
    branch.status, branch.message = Status.MAX_POINTS, "reached max_points"
    return branch
