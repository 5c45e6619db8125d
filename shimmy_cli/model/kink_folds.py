"""Fold-of-cycles curves in (V, l): where the shimmy cycles of one section turn back in V.

The damped sections' folds are non-smooth: the branch turns where a second sliding zone is
born ahead of the rear one (a sticking tip's trial deformation touching the sliding limit).
F_u does not pass through singularity there; its determinant changes sign by a jump (at
l = 0.2 m the fold's singular value is 0.016 on one side and 0.26 on the other). The kink
condition

    h(u; V, l) = max over fresh tips ahead of x_split, at every mesh time, of |q_trial| / L(x) - 1 = 0

(the line of trial deformations between two tips lies inside the limits wherever its ends do,
L being concave, so the first contact is at a tip) is continued together with F = 0 in
(u, V, l) (`KinkFoldProblem`), as long as the branch turns there: the V-components of the
section branch's tangents just behind and ahead of the kink surface have opposite signs
(`side_tangents`). Where one of them passes through zero the fold becomes smooth on that side
(`switch`). Beyond it the minimally augmented system is of no use on this discretisation (its
test function jumps by O(1) under changes of ψ of 1e-8 rad, the Jacobian switching with the
sliding of single tips); `trace_smooth_fold` follows the fold instead by a predictor along the
curve and, as corrector, the least place s on the line normal to it over the cycles there
(`fold_on_line`), which needs no second derivative and works at corners too. Units: V [m/s],
l [m].
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from enum import StrEnum

import numpy as np

from ..numerics.collocation import PeriodicMesh
from ..numerics.continuation import PointKind, continue_branch, tangent_at
from .contact import periodic_contact
from .orbit import OrbitProblem
from .parameters import ModelParameters
from .plane import axis_unit, resolve

FD_REL = 1e-7  # relative step of the central differences in l and of h's gradient


class FoldKind(StrEnum):
    """What a point of a fold curve is (the `kind` column of fold_curves.parquet)."""

    START = "start"  # the section fold it was continued from
    FOLD = "fold"
    SWITCH = "switch"  # where a fold at a kink turns smooth
    WINDOW = "window"  # on the window's edge
    SMALL = "small"  # the fold cycle below the stop amplitude: next to a degenerate Hopf point
    END = "end"  # no fold found beyond


@dataclass(frozen=True)
class FoldPoint:
    """A point of a fold curve: the fold cycle u (Ω [rad/s] and ψ [rad] on the mesh, then T
    [s]) at V [m/s], l [m]; how it was found (Newton iterations, residual) and whether the
    fold is smooth there (False: a fold at a kink)."""

    u: np.ndarray
    V: float
    l: float
    kind: FoldKind
    newton_iterations: int
    residual: float
    smooth: bool = False


@dataclass
class Orbits:
    """The collocation problem at any caster length (cached per l)."""

    params: ModelParameters
    mesh: PeriodicMesh

    def __post_init__(self):
        self._at = functools.lru_cache(maxsize=16)(lambda l: OrbitProblem(self.params, l, self.mesh))

    def at(self, l) -> OrbitProblem:
        return self._at(float(l))

    def residual(self, u, V, l):
        return self.at(l).residual(u, V)

    def jacobian(self, u, V, l):
        return self.at(l).jacobian(u, V)

    def d_dl(self, u, V, l):
        """∂F/∂l by central differences."""
        h = FD_REL * max(abs(l), 0.1)
        return (self.residual(u, V, l + h) - self.residual(u, V, l - h)) / (2 * h)


def has_kink_condition(p) -> bool:
    """Whether the model's folds at a kink can be continued by the kink condition h = 0 (the
    brush's fresh-tip kinematics, `kink_margin`); other tyres' folds are all followed by
    `trace_smooth_fold`, which takes corners."""
    return hasattr(getattr(p, "base", p), "sliding_coefficient")


def sliding_zones(p: ModelParameters, u, V, l, N):
    """(front-most x of the rear sliding zone [m], the contact field) of the orbit u (l the
    second coordinate of p's plane: `plane.resolve`)."""
    p, l = resolve(p, l)
    psi, T = u[N : 2 * N], u[2 * N]
    field = periodic_contact(p, V, l, psi, T)
    rear = field.sliding & (field.x < 0)
    return (float(field.x[rear].max()) if rear.any() else -p.a), field


def _fresh_tips(p: ModelParameters, psi, ds, l):
    """Tips that have not slid since they entered at x = a: at mesh time i the tip of age j
    (j steps of ds [m]) entered at i - j; sticking kinematics from the entry (`contact.roll`
    with x0 = a, q0 = 0). Returns (i, k = i - j mod N, j, x, q) over every i and j up to the
    longest life in the patch, as arrays of shape (N, ages)."""
    N = psi.size
    ages = int(np.ceil(3.0 * p.a / ds)) + 2
    i = np.arange(N)[:, None]
    j = np.arange(1, ages + 1)[None, :]
    k = (i - j) % N
    d = psi[i] - psi[k]
    s, r = j * ds, p.a - l
    x = l - s * np.cos(psi[i]) + r * np.cos(d)
    q = s * np.sin(psi[i]) - r * np.sin(d)
    return np.broadcast_to(i, x.shape), k, np.broadcast_to(j, x.shape), x, q


def kink_margin(p: ModelParameters, u, V, l, N, x_split, gradient=False):
    """h: the largest |q_trial| / L(x) - 1 of the tips at x_split ≤ x < a over the period,
    those tips never having slid (negative: no sliding there; 0: a sliding zone is born).
    Relative to the limit: near the leading edge q and L both vanish, and the plain excess
    |q| - L would tend to 0 there. With gradient=True also ∂h/∂(u, V) and ∂h/∂l (closed form
    at the tip of the maximum; in a parameter plane ∂h/∂x by central differences: the
    parameter enters h only through the sliding limits, if at all)."""
    model, x_plane = p, l
    p, l = resolve(p, l)
    psi, T = u[N : 2 * N], u[2 * N]
    ds = V * T / N
    i, k, j, x, q = _fresh_tips(p, psi, ds, l)
    c = p.sliding_coefficient
    limit = c * (p.a**2 - x**2)
    ahead = (x >= x_split) & (x < p.a) & (limit > 0)
    if not ahead.any():
        return (-1.0, np.zeros(u.size + 1), 0.0) if gradient else -1.0
    ratio = np.where(ahead, np.abs(q) / np.where(ahead, limit, 1.0) - 1.0, -np.inf)
    m = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    h = float(ratio[m])
    if not gradient:
        return h
    im, km, jm, xm, qm, Lm = i[m], k[m], j[m], x[m], q[m], limit[m]
    d, s, r = psi[im] - psi[km], jm * ds, p.a - l
    sq = np.sign(qm)

    # ∂ρ = sign(q) ∂q / L - |q| ∂L / L², ∂L = -2 c x ∂x
    def drho(dq, dx):
        return sq * dq / Lm + abs(qm) * 2 * c * xm * dx / Lm**2

    grad = np.zeros(u.size + 1)  # over (u, V)
    grad[N + im] += drho(s * np.cos(psi[im]) - r * np.cos(d), s * np.sin(psi[im]) - r * np.sin(d))
    grad[N + km] += drho(r * np.cos(d), r * np.sin(d))
    d_ds = drho(np.sin(psi[im]), -np.cos(psi[im]))
    grad[2 * N] = d_ds * jm * V / N  # T
    grad[-1] = d_ds * jm * T / N  # V
    if p is not model:  # the tips' geometry is the fixed caster length's
        step = FD_REL * max(abs(x_plane), 0.1)
        ends = [kink_margin(model, u, V, x_plane + e, N, x_split) for e in (step, -step)]
        return h, grad, (ends[0] - ends[1]) / (2 * step)
    return h, grad, float(drho(np.sin(d), 1.0 - np.cos(d)))


def split_between_zones(p: ModelParameters, u, V, l, N) -> float:
    """x_split half way between the rear zone's front and the fresh tip closest to sliding
    ahead of it [m]."""
    rear_front, _ = sliding_zones(p, u, V, l, N)
    p, l = resolve(p, l)
    psi, T = u[N : 2 * N], u[2 * N]
    _, _, _, x, q = _fresh_tips(p, psi, V * T / N, l)
    limit = p.sliding_coefficient * (p.a**2 - x**2)
    ahead = (x > rear_front + 0.05 * p.a) & (x < p.a) & (limit > 0)
    ratio = np.where(ahead, np.abs(q) / np.where(ahead, limit, 1.0), -np.inf)
    return 0.5 * (rear_front + float(x.flat[int(np.argmax(ratio))]))


@dataclass
class KinkFoldProblem:
    """F(u, V; l) = 0 with h(u, V; l) = 0 as a continuation problem in x = (u, V), parameter
    l (x_split [m] fixed along the curve); `TurningKink` adds where it stops."""

    orbits: Orbits
    x_split: float
    v_min: float
    v_max: float
    stop_amplitude: float
    data: dict = field(default_factory=dict)

    @property
    def N(self):
        return self.orbits.mesh.size

    def residual(self, x, l):
        u, V = x[:-1], x[-1]
        return np.append(self.orbits.residual(u, V, l), kink_margin(self.orbits.params, u, V, l, self.N, self.x_split))

    def jacobian(self, x, l):
        u, V = x[:-1], x[-1]
        F_u, F_V = self.orbits.jacobian(u, V, l)
        _, h_x, h_l = kink_margin(self.orbits.params, u, V, l, self.N, self.x_split, gradient=True)
        J = np.vstack([np.column_stack([F_u, F_V]), h_x])
        return J, np.append(self.orbits.d_dl(u, V, l), h_l)

    def record(self, x, l):
        return {"T": float(x[-2]), "psi_max": self.orbits.at(l).amplitude(x[:-1])}


def side_tangents(problem: KinkFoldProblem, x, l, offset=1e-4):
    """V-components of the section branch's unit tangent (at fixed l) just behind and just
    ahead of the kink surface h = 0, both oriented across it towards h > 0: of opposite signs
    where the branch turns at the kink (a non-smooth fold), of one sign where it only bends."""
    J, _ = problem.jacobian(x, l)
    n = J[-1] / np.linalg.norm(J[-1])
    out = []
    for side in (-1.0, 1.0):
        y = x + side * offset * max(float(np.max(np.abs(x[:-1]))), 1e-6) * n
        F_u, F_V = problem.orbits.jacobian(y[:-1], y[-1], l)
        t = tangent_at(np.column_stack([F_u, F_V]), previous=n)  # bordered by n: towards h > 0
        out.append(float(t[-1]))
    return tuple(out)


@dataclass
class TurningKink(KinkFoldProblem):
    """The kink condition, stopped where the branch no longer turns at the kink (there a
    smooth fold takes over on one side: `ended` says which side's tangent lost its V-part),
    where the cycle has shrunk below stop_amplitude [rad] or V leaves [v_min, v_max]."""

    sides: list = field(default_factory=list)
    ended: str = ""

    def stop(self, x, l):
        u, V = x[:-1], x[-1]
        if self.orbits.at(l).amplitude(u) < self.stop_amplitude:
            self.ended = FoldKind.SMALL
            return True
        if not self.v_min <= V <= self.v_max:
            self.ended = FoldKind.WINDOW
            return True
        behind, ahead = side_tangents(self, x, l)
        self.sides.append((behind, ahead))
        if behind * ahead >= 0:
            self.ended = "behind" if len(self.sides) > 1 and self.sides[-2][0] * behind <= 0 else "ahead"
            return True
        return False


def turning_kink(problem: KinkFoldProblem, x0, l, newton_options):
    """(the NewtonResult of F = 0, h = 0 at l from x0 = (u, V), whether the branch turns at the
    kink there: its side tangents' V-parts of opposite signs, `side_tangents`)."""
    from ..numerics.newton import newton

    r = newton(lambda x: problem.residual(x, l), lambda x: problem.jacobian(x, l)[0], x0, newton_options)
    if not r.converged:
        return r, False
    behind, ahead = side_tangents(problem, r.x, l)
    return r, behind * ahead < 0


def trace_kink_fold(problem_args: dict, x0, l0, options, directions=(1.0, -1.0)):
    """The non-smooth fold curve through the section fold x0 = (u, V) at l0: Newton on the
    kink condition at l0, then continuation in l both ways until the window ('window'), a
    cycle below stop_amplitude ('small'), the switch to a smooth fold ('switch', its place
    interpolated where the side tangent's V-part vanishes) or a failure ('end'). Returns
    (points [`FoldPoint`], message), or (None, why) where x0 is no fold at a kink.
    problem_args: the `TurningKink` fields."""
    from ..numerics.newton import NewtonOptions

    first = TurningKink(**problem_args)
    start, turns = turning_kink(first, x0, l0, NewtonOptions(tol=1e-10, max_iter=15))
    if not start.converged or abs(start.x[-1] / x0[-1] - 1) > 2e-3:
        return None, "the kink condition has no solution next to it"
    if not turns:
        return None, "the branch does not turn at the kink there"
    pieces = []
    for d in directions:
        problem = TurningKink(**problem_args)
        direction = np.zeros(start.x.size + 1)
        direction[-1] = d
        branch = continue_branch(problem, start.x, l0, direction, options)
        pts = [FoldPoint(pt.x[:-1], pt.x[-1], pt.p, FoldKind.FOLD, pt.newton_iterations, pt.residual) for pt in branch.points]
        pts[0] = replace(pts[0], kind=FoldKind.START)
        if problem.ended in ("behind", "ahead") and len(problem.sides) >= 2:
            k = 0 if problem.ended == "behind" else 1
            a, b = problem.sides[-2][k], problem.sides[-1][k]
            f = a / (a - b)
            p1, p2 = pts[-2], pts[-1]
            between = dict(u=p1.u + f * (p2.u - p1.u), V=p1.V + f * (p2.V - p1.V), l=p1.l + f * (p2.l - p1.l))
            pts[-1] = replace(p2, **between, kind=FoldKind.SWITCH, residual=np.nan)
        elif branch.points[-1].kind == PointKind.BOUNDARY and len(pts) >= 2:  # clipped to the window's edge in l
            p1, p2 = pts[-2], pts[-1]
            edge = options.p_max if p2.l > options.p_max else options.p_min
            f = (edge - p1.l) / (p2.l - p1.l)
            pts[-1] = replace(
                p2, u=p1.u + f * (p2.u - p1.u), V=p1.V + f * (p2.V - p1.V), l=edge, kind=FoldKind.WINDOW, residual=np.nan
            )
        else:
            ended = problem.ended if problem.ended in (FoldKind.SMALL, FoldKind.WINDOW) else FoldKind.END
            pts[-1] = replace(pts[-1], kind=FoldKind(ended))
        pieces.append(pts)
    back, fwd = pieces if len(pieces) == 2 else (pieces[0][:1], pieces[0])
    return back[::-1] + fwd[1:], "ok"


@dataclass
class LineProblem:
    """The orbits along a line of the (V, l) plane, (V, l) = origin + s · direction, as a
    one-parameter continuation problem in s: where this family of cycles turns in s, the line
    crosses a fold curve."""

    orbits: Orbits
    origin: tuple[float, float]
    direction: tuple[float, float]

    def at(self, s):
        return self.origin[0] + s * self.direction[0], self.origin[1] + s * self.direction[1]

    def residual(self, u, s):
        V, l = self.at(s)
        return self.orbits.residual(u, V, l)

    def jacobian(self, u, s):
        V, l = self.at(s)
        F_u, F_V = self.orbits.jacobian(u, V, l)
        return F_u, F_V * self.direction[0] + self.orbits.d_dl(u, V, l) * self.direction[1]

    def record(self, u, s):
        return {"psi_max": self.orbits.at(self.at(s)[1]).amplitude(u)}


BEND = 0.01  # scaled plane: the corrector's aimed offset from the predicted point (about h² × curvature / 2)
FAILED = 1e6  # s where Newton failed: finite, so that Brent's arithmetic stays finite
CHORD_ITERATIONS = 25
CHORD_RATE = 0.5  # chord iterations stop where the residual falls slower than this per iteration


def _amplitude_solver(problem: LineProblem, options):
    """s(A): the place on the line of the cycle with Ω(0) = A [rad/s] (Ω at ψ = 0, the phase
    condition's point), by Newton on (u, s). The cycles of one call lie close together: each
    solve starts from the line through the two solved cycles nearest in A (the nearest alone
    while there is one) and runs chord iterations with the factorised Jacobian of the full
    Newton solve nearest in A (at a corner of the family, those on its two sides differ); full
    Newton where those do not converge. Returns (function A -> s, FAILED where Newton fails;
    the solutions {A: (u, s, result)}; solve(A, u0, s0) -> NewtonResult)."""
    from scipy.linalg import lu_factor, lu_solve

    from ..numerics.newton import Inadmissible, NewtonResult, newton

    solved: dict[float, tuple] = {}
    factors: dict[float, tuple] = {}  # A -> LU of a Jacobian at the cycle of Ω(0) = A

    def F(x, A):
        return np.append(problem.residual(x[:-1], x[-1]), x[0] - A)

    def J(x):
        F_u, F_s = problem.jacobian(x[:-1], x[-1])
        row = np.zeros(x.size)
        row[0] = 1.0
        return np.vstack([np.column_stack([F_u, F_s]), row])

    def chord(x, A):
        lu = factors[min(factors, key=lambda a: abs(a - A))]
        try:
            f = F(x, A)
            last = np.inf
            for it in range(1, CHORD_ITERATIONS + 1):
                x = x - lu_solve(lu, f)
                f = F(x, A)
                res = float(np.max(np.abs(f)))
                if res < options.tol:
                    return NewtonResult(x, it, res, True, None)
                if not res < CHORD_RATE * last:
                    return None  # too slow (or diverging): this Jacobian is too far from here
                last = res
        except Inadmissible:  # an iterate left the model's domain (T < 0, too fast)
            pass
        return None

    def solve(A, u0, s0):
        x0 = np.append(u0, s0)
        result = chord(x0, A) if factors else None
        if result is None:
            result = newton(lambda x: F(x, A), J, x0, options)
            if result.converged and result.jacobian is not None:
                factors[A] = lu_factor(result.jacobian)
        return result

    def guess(A):
        """(u, s) on the line through the two solved cycles nearest in A."""
        near = sorted((a for a in solved if solved[a][1] < FAILED), key=lambda a: abs(a - A))
        u0, s0, _ = solved[near[0]]
        if len(near) < 2:
            return u0, s0
        u1, s1, _ = solved[near[1]]
        f = (A - near[0]) / (near[1] - near[0])
        return u0 + f * (u1 - u0), s0 + f * (s1 - s0)

    def s_of(A):
        A = float(A)
        if A not in solved:
            r = solve(A, *guess(A))
            solved[A] = (r.x[:-1], float(r.x[-1]), r) if r.converged else (None, FAILED, r)
        return solved[A][1]

    return s_of, solved, solve


def fold_on_line(orbits: Orbits, problem: LineProblem, u_guess, width=0.04, tol=1e-3):
    """The turning point of the cycles on the line: the least s over the family of cycles
    parametrised by A = Ω(0), by bracketing around u_guess's A (relative half-width `width`)
    and bounded Brent to a relative tol in A (s is quadratic in A at a smooth minimum, so the
    fold's place is far more accurate than A). Smooth or a corner: the rise of s over 4δ
    beyond the minimum is 16 times that over δ at a smooth minimum, 4 times at a corner.
    Returns (u, V, l, newton iterations, residual, smooth) or None (no minimum found)."""
    from scipy.optimize import minimize_scalar

    from ..numerics.newton import NewtonOptions

    options = NewtonOptions(tol=1e-10, max_iter=8, stall=2)
    s_of, solved, solve = _amplitude_solver(problem, options)
    N = orbits.mesh.size
    A0 = float(u_guess[0])
    if A0 <= 0:
        return None  # not a cycle's Ω(0) (a predictor overshot)
    first = solve(A0, u_guess, 0.0)
    if not first.converged or np.max(np.abs(first.x[N : 2 * N])) < 0.2 * np.max(np.abs(u_guess[N : 2 * N])):
        return None  # no cycle of this size near the line, or Newton fell onto ψ ≡ 0
    solved[A0] = (first.x[:-1], float(first.x[-1]), first)
    lo, mid, hi = A0 * (1 - width), A0, A0 * (1 + width)
    for _ in range(10):  # walk downhill, each step twice the last, until the middle is the least
        if s_of(lo) < s_of(mid):
            lo, mid, hi = (lo - 2 * (mid - lo) if lo > 2 * (mid - lo) else lo / 2), lo, mid
        elif s_of(hi) < s_of(mid):
            lo, mid, hi = mid, hi, hi + 2 * (hi - mid)
        else:
            break
    else:
        return None
    if s_of(mid) >= FAILED or lo <= 0:
        return None
    best = minimize_scalar(s_of, bounds=(lo, hi), method="bounded", options=dict(xatol=tol * A0))
    A = float(best.x)
    u, s_min, result = solved[A]
    if s_min >= FAILED:
        return None
    d = 1e-2 * A  # ten times the tolerance: the rise is s's, not the error of the minimum's place
    rise = [s_of(A + k * d) - s_min for k in (1, 4)]
    smooth = bool(rise[1] > 8 * rise[0]) if rise[0] > 0 else True
    V, l = problem.at(s_min)
    return u, V, l, result.iterations, result.residual, smooth


def trace_smooth_fold(
    orbits: Orbits, u, V, l, heading, stop_amplitude, window, step=0.4, step_max=1.6, max_points=60, on_corner=None
):
    """The fold curve from (u, V, l) onwards, heading (dV, dl) its direction there, by a
    predictor along the curve and, as corrector, the turning point of the cycles on the line
    through the predicted point normal to it (`fold_on_line`): for smooth and non-smooth folds
    alike. (V, l) are measured in the scaled plane (V / 0.05 m/s, l / 0.01 m; a parameter
    plane's second axis in `plane.axis_unit`). After two
    smooth folds in a row the step adapts to the curve's bending (the corrector's offset from
    the predicted point kept near BEND, the step at most step_max); otherwise (the start,
    corners) it grows by half up to step (at a smooth fold whose cycle is below
    10 stop_amplitude, step / 4); it is halved, down to step / 16, where no fold is found. Ends where the
    fold cycle is below stop_amplitude [rad] ('small': next to a degenerate Hopf point), at the
    window (V, l) ∈ [v_min, v_max] × [l_min, l_max] or where no fold is found ('end').
    Returns [`FoldPoint`]."""
    unit = np.array([0.05, axis_unit(orbits.params)])
    # the side of the fold curve with cycles: probe at fixed l, slightly above and below V
    from ..numerics.newton import NewtonOptions, newton

    probe = newton(
        lambda x: orbits.residual(x, V * 1.002, l),
        lambda x: orbits.jacobian(x, V * 1.002, l)[0],
        u,
        NewtonOptions(tol=1e-10, max_iter=15),
    )
    cycle_side = 1.0 if probe.converged and orbits.at(l).amplitude(probe.x) > 0.2 * orbits.at(l).amplitude(u) else -1.0
    t = np.asarray(heading, float) / unit
    t /= np.linalg.norm(t)
    n_prev = np.array([cycle_side, 0.0])  # towards the cycles: at the start, along V
    out = []
    h = step
    du = None  # the fold cycle's change per unit of arclength (scaled plane), once known
    while len(out) < max_points:
        n = np.array([-t[1], t[0]])
        if n @ n_prev < 0:
            n = -n  # the cycles' side, kept from point to point
        centre = np.array([V, l]) / unit + h * t
        problem = LineProblem(orbits, tuple(centre * unit), tuple(n * unit))
        found = fold_on_line(orbits, problem, u if du is None else u + h * du)
        if found is None and du is not None:
            found = fold_on_line(orbits, problem, u)
        if found is None:
            if h > step / 16:
                h /= 2
                continue
            out.append(FoldPoint(u, V, l, FoldKind.END, 0, np.nan, True))
            return out
        u_new, V_new, l_new, its, res, smooth = found
        bend = abs(float(np.dot((np.array([V_new, l_new]) / unit - centre), n)))
        amp = orbits.at(l_new).amplitude(u_new)
        inside = window[0] <= V_new <= window[1] and window[2] <= l_new <= window[3]
        kind = FoldKind.SMALL if amp < stop_amplitude else (FoldKind.FOLD if inside else FoldKind.WINDOW)
        out.append(FoldPoint(u_new, V_new, l_new, kind, its, res, smooth))
        if kind != FoldKind.FOLD:
            return out
        d = (np.array([V_new, l_new]) - np.array([V, l])) / unit
        if not smooth and on_corner is not None:
            beyond = on_corner(u_new, V_new, l_new, tuple(d * unit))
            if beyond is not None:
                return out + beyond
        t, n_prev = d / np.linalg.norm(d), n
        du = (u_new - u) / np.linalg.norm(d)
        u, V, l = u_new, V_new, l_new
        # the corrector's offset grows like h² × curvature: aim at BEND (the curve bends onto
        # the Hopf curve next to the degenerate Hopf point, and the steps shrink there)
        if smooth and len(out) >= 2 and out[-2].smooth:  # this fold and the one before it smooth
            h = min(step_max, h * float(np.clip(np.sqrt(BEND / max(bend, 1e-12)), 0.5, 2.0)))
        else:  # the start, and corners (a corner's minimum is where the cycles beyond it stop)
            h = min(step if amp > 10 * stop_amplitude or not smooth else step / 4, 1.5 * h)
    return out
