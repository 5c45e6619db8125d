"""Pseudo-arclength continuation of F(x, p) = 0, F: R^{n+1} → R^n. Knows nothing of tyres.

Problem → options → algorithm → result, in the manner of BifurcationKit: the problem is any
object with `residual(x, p)`, `jacobian(x, p) -> (F_x, F_p)` and, optionally, `record(x, p)`
(a dict stored with every point), `stop(x, p)` (end the branch, e.g. the amplitude back at
zero at a Hopf point; checked at every point and where p turns) and `crossed(x_old, x_new)`
(the stop condition's zero passed between two points, e.g. an orbit turned into its mirror
image). `continue_branch` predicts along the secant (the tangent at the first
step), corrects by Newton on F together with the arclength condition, adapts the step, and
records events: a fold (turning point in p), leaving the window, the stop condition, or the end
after repeated Newton failures. The `Branch` it returns says why it ended (`Status`).

Piecewise-smooth problems: where the branch has a corner (the Jacobian jumps), or a small gap
(the residual jumps across a switching surface that the branch meets almost tangentially), the
hyperplane corrector fails at every step once the predictor is past the corner. Then
`_pass_corner` intersects the solution set with spheres |v - v_k| = h of growing radius, the
branch behind deflated away (Farrell's deflation), so that it finds the branch beyond the corner
whatever its angle; the last point before it is recorded as a `kink`, or as a non-smooth `fold`
(smooth = False) when p turns there.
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
    "segment_distances",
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
    corners: bool = True  # pass corners and small gaps of piecewise-smooth problems (sphere corrector)
    # a correction that moves further than max_correction × step from the predictor has jumped
    # (to another branch, or across a sharp corner to the branch beyond it): the step is halved
    max_correction: float = 0.5
    # a step after which the tangent has turned by more than max_turn [rad] is halved: near a
    # sharp corner it would land on the branch beyond the corner and be oriented back to it
    max_turn: float = math.pi / 6
    # a step that changes p by more than max_dp is halved (inf: no limit): where solution
    # branches lie close together in p, a long step can land on a neighbouring one
    max_dp: float = math.inf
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
        if not 0 < self.max_turn <= math.pi:
            raise ValueError(f"ContinuationOptions: max_turn = {self.max_turn} must be in (0, pi]")
        if not 0 < self.max_correction <= 1:
            raise ValueError(f"ContinuationOptions: max_correction = {self.max_correction} must be in (0, 1]")
        if not self.max_dp > 0:
            raise ValueError(f"ContinuationOptions: max_dp = {self.max_dp} must be positive")
        if not self.grow >= 1:
            raise ValueError(f"ContinuationOptions: grow = {self.grow} must be at least 1")


class PointKind(StrEnum):
    """What a point of a branch is."""

    START = "start"
    REGULAR = "regular"
    FOLD = "fold"  # p turns (located between two points, or the point before a corner where p turns)
    KINK = "kink"  # the point before a corner of the branch where p goes on
    STOP = "stop"  # the problem's stop condition holds
    BOUNDARY = "boundary"  # the first point beyond [p_min, p_max]
    END = "end"  # Newton failed at every step down to step_min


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
    kind: PointKind
    newton_iterations: int
    residual: float
    data: dict = field(default_factory=dict)  # the problem's record(x, p)
    smooth: bool = True  # False for a kink, and a fold at a kink (p turns at a corner)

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
    A correction that lands further than max_correction × h from the predictor, or moves p by
    more than max_dp, may have jumped to another branch: it counts as a failure (and the step
    is halved)."""
    v_pred = v + h * t

    def augmented(w):
        return np.append(curve.F(w), t @ (w - v_pred))

    def augmented_jac(w):
        return np.vstack([curve.jac(w), t])

    r = newton(augmented, augmented_jac, v_pred, o.newton)
    ok = r.converged and np.linalg.norm(r.x - v_pred) <= o.max_correction * h
    ok = ok and abs(r.x[-1] - v[-1]) * curve.scale[-1] <= o.max_dp
    J_F = None if r.jacobian is None else r.jacobian[:-1]
    return r.x, r.iterations, r.residual, ok, J_F


def _locate_fold(curve, v, t, h, t_end, o, iterations=12):
    """(v, its, res, smooth) between v (tangent t) and the step h (tangent t_end there) where
    the p-component of the tangent vanishes, by the secant method on the step length, kept
    inside the bracket [h0, h1] where that component changes sign (bisection where the secant
    leaves it). smooth = False where the tangents at the ends of the final bracket still differ
    by more than max_turn (the bracket shrank onto a corner: a fold at a kink). None if a
    correction fails."""
    h0, t0, h1, t1 = 0.0, t, h, t_end
    best = None
    for _ in range(iterations):
        g0, g1 = t0[-1], t1[-1]
        hm = h1 - g1 * (h1 - h0) / (g1 - g0) if g1 != g0 else 0.5 * (h0 + h1)
        if not h0 + 1e-3 * (h1 - h0) < hm < h1 - 1e-3 * (h1 - h0):
            hm = 0.5 * (h0 + h1)
        vm, its, res, ok, Jm = _corrector(curve, v, t, hm, o)
        if not ok:
            break
        tm = tangent_at(Jm, t)
        best = [vm, its, res, True]
        if abs(tm[-1]) < 1e-8:
            return tuple(best)
        if tm[-1] * g0 > 0:
            h0, t0 = hm, tm
        else:
            h1, t1 = hm, tm
    if best is not None:
        best[3] = bool(t0 @ t1 >= math.cos(o.max_turn))
    return None if best is None else tuple(best)


def _sphere_newton(curve: _Scaled, centre, h, w0, o: ContinuationOptions, avoid=()):
    """Newton on F(w) = 0, |w - centre| = h from w0, deflated at the known solutions `avoid`:
    the residual is multiplied by m(w) = Π (1 + h²/|w - a|²), which keeps Newton away from
    them (the deflated step is the plain step δ times 1 / (1 - δ·∇log m)).
    Returns (w, iterations, residual, Jacobian of F) or None."""
    w = np.array(w0, dtype=float)
    try:
        for it in range(1, o.newton.max_iter + 3):
            G = np.append(curve.F(w), (np.sum((w - centre) ** 2) - h * h) / (2 * h))
            dx = np.linalg.solve(np.vstack([curve.jac(w), (w - centre) / h]), -G)
            grad_log_m = np.zeros_like(w)
            for a in avoid:
                d = w - a
                r2 = float(d @ d)
                if r2 < (1e-6 * h) ** 2:
                    return None  # drawn into a removed root
                grad_log_m -= 2.0 * h * h * d / (r2 * (r2 + h * h))
            w = w + dx / (1.0 - float(grad_log_m @ dx))
            if not np.all(np.isfinite(w)):
                return None
            res = float(np.max(np.abs(curve.F(w))))
            if res <= o.newton.tol and np.max(np.abs(dx)) < o.newton.effective_step_tol * max(1.0, np.max(np.abs(w))):
                return w, it, res, curve.jac(w)
    except (Inadmissible, np.linalg.LinAlgError):
        return None
    return None


def segment_distances(w, points) -> tuple[np.ndarray, np.ndarray]:
    """(distance from w to each segment of the polyline through points (rows), each segment's
    length)."""
    a, ab = points[:-1], np.diff(points, axis=0)
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    s = np.clip(np.einsum("ij,ij->i", w - a, ab) / length2, 0.0, 1.0)
    return np.linalg.norm(w - a - s[:, None] * ab, axis=1), np.sqrt(length2)


def _distance_to_polyline(w, points):
    """Distance from w to the polyline through points (rows)."""
    return float(np.min(segment_distances(w, points)[0]))


def _pass_corner(curve: _Scaled, past, t, o: ContinuationOptions):
    """The first point of the branch beyond a corner or gap just ahead of v = past[-1] (tangent
    t), past: the branch so far (scaled points, oldest first). On spheres around v of
    radius 4 step_min, doubling up to step_max, a solution that is not on the branch behind:
    Newton from guesses along the one-sided tangent of the piece just past v (both ways) and
    along t, deflated at every point of the past it converges to. Returns (w, iterations,
    residual, Jacobian) or None (no branch beyond)."""
    v = past[-1]
    h = 4 * o.step_min
    while h <= o.step_max:
        try:  # the piece beyond: its one-sided tangent at a probe just past the corner
            n = tangent_at(curve.jac(v + h * t))
        except (Inadmissible, np.linalg.LinAlgError, ValueError):
            n = t
        avoid = []
        for guess in (v + h * n, v - h * n, v + h * t, v - h * t):
            for _ in range(3):
                if any(np.linalg.norm(guess - a) < 1e-3 * h for a in avoid):
                    break  # deflation cannot start on a root it removes
                found = _sphere_newton(curve, v, h, guess, o, avoid)
                if found is None:
                    break
                if _distance_to_polyline(found[0], past) > 0.02 * h:
                    return found
                avoid.append(found[0])  # on the past: remove it and try again
        h *= 2.0
    return None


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
    crossed = getattr(problem, "crossed", None)

    def point(v, kind, its, res, smooth=True):
        u = v * scale
        return BranchPoint(u, kind, its, res, record(u[:-1], u[-1]) if record else {}, smooth)

    start = newton(curve.F, curve.jac, u0 / scale, o.newton)
    if not start.converged:
        failed = point(start.x, PointKind.END, start.iterations, start.residual)
        return Branch([failed], Status.START_FAILED, "the start point did not converge")
    v = start.x
    branch = Branch([point(v, PointKind.START, start.iterations, start.residual)])
    t = tangent_at(curve.jac(v), np.asarray(direction, float) / scale)
    h = o.step
    for _ in range(o.max_points - 1):
        corner = False
        while True:
            v_new, its, res, ok, J_new = _corrector(curve, v, t, h, o)
            if ok:
                t_new = tangent_at(J_new, v_new - v)
                if t_new @ t >= math.cos(o.max_turn):
                    break
            h /= 2.0
            if h < o.step_min:
                past = branch.u / scale
                passed = _pass_corner(curve, past, t, o) if o.corners and len(past) > 1 else None
                if passed is None:
                    branch.points[-1].kind = PointKind.END
                    branch.status = Status.STEP_TOO_SMALL
                    branch.message = f"Newton failed below the smallest step at p = {v[-1] * scale[-1]:.6g}"
                    return branch
                v_new, its, res, J_new = passed
                if abs(v_new[-1] - v[-1]) * scale[-1] > o.max_dp:  # beyond a corner, on another branch
                    branch.points[-1].kind = PointKind.END
                    branch.status = Status.STEP_TOO_SMALL
                    branch.message = f"the corner pass at p = {v[-1] * scale[-1]:.6g} jumped by more than max_dp"
                    return branch
                h, corner = float(np.linalg.norm(v_new - v)), True
                t_new = tangent_at(J_new, v_new - v)
                break
        if corner:  # the last point is (within step_min of) the corner: p may turn there
            last = branch.points[-1]
            if last.kind == PointKind.REGULAR:
                last.kind = PointKind.FOLD if (v_new[-1] - v[-1]) * t[-1] < 0 else PointKind.KINK
                last.smooth = False
        elif t_new[-1] * t[-1] < 0:  # p turned: locate the fold between v and v_new
            fold = _locate_fold(curve, v, t, h, t_new, o)
            if fold is not None:
                u_fold = fold[0] * scale
                if stop is not None and stop(u_fold[:-1], u_fold[-1]):
                    # p turns where the stop condition holds: at a Hopf point the branch turns
                    # back through zero amplitude onto its own mirror image; it ends there
                    branch.points.append(point(fold[0], PointKind.STOP, fold[1], fold[2]))
                    branch.status, branch.message = Status.STOPPED, "stop condition met where p turns"
                    return branch
                branch.points.append(point(fold[0], PointKind.FOLD, fold[1], fold[2], smooth=fold[3]))
        if not (p_lo <= v_new[-1] <= p_hi):
            branch.points.append(point(v_new, PointKind.BOUNDARY, its, res))
            branch.status, branch.message = Status.WINDOW, f"left the window at p = {v_new[-1] * scale[-1]:.6g}"
            return branch
        u_new = v_new * scale
        if stop is not None and stop(u_new[:-1], u_new[-1]):
            branch.points.append(point(v_new, PointKind.STOP, its, res))
            branch.status, branch.message = Status.STOPPED, "stop condition met"
            return branch
        if crossed is not None and crossed(branch.points[-1].x, u_new[:-1]):
            # the step passed the stop condition's zero between two points (an orbit and its
            # mirror image): the branch ends at its last point before it
            branch.points[-1].kind = PointKind.STOP
            branch.status, branch.message = Status.STOPPED, "passed the stop condition between two points"
            return branch
        branch.points.append(point(v_new, PointKind.REGULAR, its, res))
        v, t = v_new, t_new
        if its <= o.easy_iterations:
            h = min(h * o.grow, o.step_max)
    branch.status, branch.message = Status.MAX_POINTS, "reached max_points"
    return branch
