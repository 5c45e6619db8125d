"""Pseudo-arclength continuation of F(x, λ) = 0, F: R^{n+1} → R^n. Knows nothing of tyres.

COCO-like: the problem is a zero function (and optionally its Jacobian); the algorithm
predicts along the secant (the tangent at the first step), corrects by Newton on F together
with the arclength condition, adapts the step, and records events: a fold (turning point in
λ), leaving the parameter window, a user's stop condition (e.g. the amplitude dropping to zero
at a Hopf point), or the end of the branch after repeated Newton failures.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ContinuationOptions:
    step: float = 0.01  # initial arclength step (in the scaled variables)
    step_min: float = 1e-5
    step_max: float = 0.1
    max_points: int = 200
    newton_tol: float = 1e-9  # on the max-norm of F
    newton_max_iter: int = 8
    lam_min: float = -np.inf
    lam_max: float = np.inf
    grow: float = 1.5  # step growth after an easy correction
    easy_iterations: int = 4
    scale: np.ndarray | None = None  # typical size of each component of u (arclength metric)


@dataclass
class BranchPoint:
    u: np.ndarray  # (x, λ)
    kind: str  # start, regular, fold, stop, boundary, end
    newton_iterations: int
    residual: float


@dataclass
class Branch:
    points: list[BranchPoint] = field(default_factory=list)
    message: str = ""

    @property
    def u(self) -> np.ndarray:
        return np.array([pt.u for pt in self.points])


def fd_jacobian(F, u, rel_step=1e-7):
    """Dense forward-difference Jacobian of F at u (the reference method)."""
    f0 = F(u)
    J = np.empty((f0.size, u.size))
    for k in range(u.size):
        h = rel_step * max(1.0, abs(u[k]))
        du = np.zeros_like(u)
        du[k] = h
        J[:, k] = (F(u + du) - f0) / h
    return J


class Inadmissible(ValueError):
    """Raised by a zero problem evaluated outside its domain (a wild Newton iterate): the
    Newton step counts as failed and continuation halves its step."""


def newton(F, jac, u, tangent=None, u_pred=None, tol=1e-9, max_iter=12, return_jacobian=False):
    """Newton on F(u) = 0, plus tangent·(u - u_pred) = 0 when a tangent is given.

    Returns (u, iterations, residual, converged) and, if asked, the last Jacobian of F (taken
    one step before the returned u: good enough for a tangent).
    """
    out = _newton(F, jac, u, tangent, u_pred, tol, max_iter)
    return out if return_jacobian else out[:4]


def _newton(F, jac, u, tangent, u_pred, tol, max_iter):
    try:
        return _newton_iterations(F, jac, np.array(u, dtype=float), tangent, u_pred, tol, max_iter)
    except Inadmissible:
        return u, max_iter, np.inf, False, None


def _newton_iterations(F, jac, u, tangent, u_pred, tol, max_iter):
    J_F = None
    f = F(u)
    for it in range(1, max_iter + 1):
        J = J_F = jac(u)
        rhs = f
        if tangent is not None:
            rhs = np.append(f, tangent @ (u - u_pred))
            J = np.vstack([J, tangent])
        try:
            du = np.linalg.solve(J, -rhs) if J.shape[0] == J.shape[1] else np.linalg.lstsq(J, -rhs, rcond=None)[0]
        except np.linalg.LinAlgError:
            return u, it, np.inf, False, J_F
        u = u + du
        if not np.all(np.isfinite(u)):
            return u, it, np.inf, False, J_F
        f = F(u)
        res = np.max(np.abs(f))
        if res < tol and np.max(np.abs(du)) < 1e3 * tol * max(1.0, np.max(np.abs(u))):
            return u, it, float(res), True, J_F
    return u, max_iter, float(np.max(np.abs(f))), False, J_F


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


def _corrector(F, jac, u, t, h, o):
    """Newton from the predictor u + h t on the hyperplane normal to t. A correction that
    lands further from the predictor than the step itself has jumped to another branch:
    it counts as a failure (and the step is halved)."""
    u_pred = u + h * t
    u_new, its, res, ok, J = newton(
        F, jac, u_pred, tangent=t, u_pred=u_pred, tol=o.newton_tol, max_iter=o.newton_max_iter, return_jacobian=True
    )
    if ok and np.linalg.norm(u_new - u_pred) > h:
        ok = False
    return u_new, its, res, ok, J


def _locate_fold(F, jac, u, t, h, t_lam_end, o, iterations=8):
    """The point between u (tangent t) and the step h where the λ-component of the tangent
    vanishes, by the secant method on the step length. None if a correction fails."""
    h0, g0, h1, g1 = 0.0, t[-1], h, t_lam_end
    best = None
    for _ in range(iterations):
        hm = h1 - g1 * (h1 - h0) / (g1 - g0) if g1 != g0 else 0.5 * (h0 + h1)
        hm = min(max(hm, 0.05 * h), 0.95 * h)
        um, its, res, ok, Jm = _corrector(F, jac, u, t, hm, o)
        if not ok:
            return best
        gm = tangent_at(Jm, t)[-1]
        best = BranchPoint(um, "fold", its, res)
        if abs(gm) < 1e-8:
            break
        if gm * g0 > 0:
            h0, g0 = hm, gm
        else:
            h1, g1 = hm, gm
    return best


def continue_branch(F, u0, direction, jac=None, options: ContinuationOptions | None = None, stop=None) -> Branch:
    """Follow the solution curve of F(u) = 0 through u0 (u = (x, λ), λ last).

    direction: a vector roughly along the branch (its λ-sign picks the way to go).
    stop(u) -> bool ends the branch with kind 'stop' (e.g. amplitude back to zero).
    """
    o = options or ContinuationOptions()
    if o.scale is not None:  # continue in scaled variables v = u / scale
        sc = np.asarray(o.scale, dtype=float)
        F_u, jac_u = F, jac or (lambda u: fd_jacobian(F, u))
        lam_scale = sc[-1]
        scaled = ContinuationOptions(
            **{**o.__dict__, "scale": None, "lam_min": o.lam_min / lam_scale, "lam_max": o.lam_max / lam_scale}
        )
        branch = continue_branch(
            lambda v: F_u(v * sc),
            np.asarray(u0) / sc,
            np.asarray(direction) / sc,
            jac=lambda v: jac_u(v * sc) * sc[None, :],
            options=scaled,
            stop=(lambda v: stop(v * sc)) if stop else None,
        )
        for pt in branch.points:
            pt.u = pt.u * sc
        return branch
    jac = jac or (lambda u: fd_jacobian(F, u))
    u, its, res, ok = newton(F, jac, u0, tol=o.newton_tol, max_iter=o.newton_max_iter)
    if not ok:
        return Branch([BranchPoint(u, "end", its, res)], message="the start point did not converge")
    branch = Branch([BranchPoint(u, "start", its, res)])
    t = tangent_at(jac(u), np.asarray(direction, float))
    h = o.step
    for _ in range(o.max_points - 1):
        while True:
            u_new, its, res, ok, J_new = _corrector(F, jac, u, t, h, o)
            if ok:
                break
            h /= 2.0
            if h < o.step_min:
                branch.points[-1].kind = "end"
                branch.message = f"Newton failed below the smallest step at λ = {u[-1]:.6g}"
                return branch
        t_new = tangent_at(J_new, u_new - u)
        kind = "regular"
        if t_new[-1] * t[-1] < 0:  # λ turned: locate the fold between u and u_new
            fold = _locate_fold(F, jac, u, t, h, t_new[-1], o)
            if fold is not None:
                branch.points.append(fold)
        lam = u_new[-1]
        if not (o.lam_min <= lam <= o.lam_max):
            branch.points.append(BranchPoint(u_new, "boundary", its, res))
            branch.message = f"left the window at λ = {lam:.6g}"
            return branch
        if stop is not None and stop(u_new):
            branch.points.append(BranchPoint(u_new, "stop", its, res))
            branch.message = "stop condition met"
            return branch
        branch.points.append(BranchPoint(u_new, kind, its, res))
        u, t = u_new, t_new
        if its <= o.easy_iterations:
            h = min(h * o.grow, o.step_max)
    branch.message = "reached max_points"
    return branch
