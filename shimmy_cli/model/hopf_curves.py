"""Hopf curves in the (V, l) plane, traced on the exact characteristic function D(iω; V, l) = 0.

On the imaginary axis λ = iω, D depends on V only through the delay phase φ = 2aω/V, and
one of its two real equations fixes ω(φ, l) (`linear.imaginary_axis_residual`). The Hopf set
is then the zero set of one real function R(φ, l): a curve in the (φ, l) plane, followed here
by pseudo-arclength continuation and mapped to V = 2aω/φ. Starts: every sign change of R along
levels of l and along levels of φ (two independent scans), so that a curve is found wherever
it crosses either family of levels, however narrow its lobe in V.

Codimension-two points on the curves: `hopf_hopf` (two curves cross in (V, l): two root pairs
on the axis at once), `degenerate_hopf` (δ changes sign along a curve) and, without joint
damping, `neutral_line` (a curve meets l = a, where D = J λ² + k I2 for every V).

Units: V [m/s], l [m], ω [rad/s], φ [rad].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..numerics.continuation import ContinuationOptions, Status, continue_branch
from ..numerics.newton import NewtonOptions, newton
from ..numerics.roots import bracketed_roots, sign_changes
from . import linear
from .interface import neutral_line
from .parameters import ModelParameters
from .plane import ParameterPlane

_FD = 1e-7  # relative step of the central differences of R


@dataclass(frozen=True)
class Window:
    """The rectangle V ∈ [v_min, v_max] m/s, l ∈ [l_min, l_max] m."""

    v_min: float
    v_max: float
    l_min: float
    l_max: float

    def contains(self, V, l) -> bool:
        return self.v_min <= V <= self.v_max and self.l_min <= l <= self.l_max


@dataclass
class HopfCurve:
    """One Hopf curve: points along it (phase φ [rad], l [m], V [m/s], ω [rad/s]) and how each
    end was reached ('window': left the window, 'loop': closed, 'failed': Newton failed)."""

    phi: np.ndarray
    l: np.ndarray
    V: np.ndarray
    omega: np.ndarray
    ends: tuple[str, str] = ("window", "window")
    data: dict = field(default_factory=dict)


def speed_and_frequency(p: ModelParameters, phi, l):
    """(V [m/s], ω [rad/s]) of the imaginary-axis root with delay phase φ at caster length l
    (nan where ω² < 0 or ω ≤ 0: no root on the axis there)."""
    omega, _ = linear.imaginary_axis_residual(p, phi, l)
    omega = np.where(omega > 0, omega, np.nan)
    return p.phase_length * omega / phi, omega


def _residuals(p, phi, l):
    return np.asarray(linear.imaginary_axis_residual(p, phi, l)[1], dtype=float)


def _residual(p, phi, l):
    return float(_residuals(p, phi, l))


def _d_phi(p, phi, l, rel=_FD):
    """∂R/∂φ by a central difference of relative step rel."""
    hp = rel * max(1.0, abs(phi))
    return (_residual(p, phi + hp, l) - _residual(p, phi - hp, l)) / (2 * hp)


def _gradient(p, phi, l):
    """(∂R/∂φ, ∂R/∂l) by central differences."""
    hl = _FD * max(0.1, abs(l))
    return _d_phi(p, phi, l), (_residual(p, phi, l + hl) - _residual(p, phi, l - hl)) / (2 * hl)


@dataclass
class _PhaseProblem:
    """R(φ, l) = 0 for the continuation engine: x = (φ,), p = l; the branch stops where V
    leaves the window or the curve closes on its start."""

    params: ModelParameters
    window: Window
    closure: float  # distance in scaled (φ, l) at which a curve counts as closed
    scale: np.ndarray
    start: np.ndarray | None = None
    far: bool = False  # has the branch been further than 3 closure distances from its start?
    closed: bool = False

    def residual(self, x, l):
        return np.array([_residual(self.params, x[0], l)])

    def jacobian(self, x, l):
        g_phi, g_l = _gradient(self.params, x[0], l)
        return np.array([[g_phi]]), np.array([g_l])

    def stop(self, x, l):
        V, _ = speed_and_frequency(self.params, x[0], l)
        if not np.isfinite(V) or not self.window.contains(float(V), l):
            return True
        d = np.linalg.norm((np.array([x[0], l]) - self.start) / self.scale)
        self.far = self.far or d > 3 * self.closure
        self.closed = self.far and d < self.closure
        return self.closed


def _polish_on_level(p, phi, l, along_l: bool):
    """The root of R near (φ, l) on the level l = const (along_l: φ = const); None if Newton
    fails. Returns (φ, l)."""
    if along_l:
        r = newton(lambda x: np.array([_residual(p, phi, x[0])]), None, [l], NewtonOptions(tol=1e-11, max_iter=20))
        return (phi, float(r.x[0])) if r.converged else None
    r = newton(lambda x: np.array([_residual(p, x[0], l)]), None, [phi], NewtonOptions(tol=1e-11, max_iter=20))
    return (float(r.x[0]), l) if r.converged else None


def _window_exit(p, inside, outside, window: Window):
    """The point of the curve where it crosses the window's edge between the points inside and
    outside (φ, l): Newton on R = 0 together with the violated edge condition."""
    V_in = float(speed_and_frequency(p, *inside)[0])
    V_out = float(speed_and_frequency(p, *outside)[0])
    if outside[1] > window.l_max or outside[1] < window.l_min:
        edge = window.l_max if outside[1] > window.l_max else window.l_min

        def condition(u):
            return u[1] - edge

        frac = (edge - inside[1]) / (outside[1] - inside[1])
    else:
        edge = window.v_max if not (V_out < window.v_min) and (not np.isfinite(V_out) or V_out > window.v_max) else window.v_min

        def condition(u):
            return float(speed_and_frequency(p, *u)[0]) - edge

        frac = (edge - V_in) / (V_out - V_in) if np.isfinite(V_out) and V_out != V_in else 0.5
    guess = np.asarray(inside) + np.clip(frac, 0.0, 1.0) * (np.asarray(outside) - np.asarray(inside))
    return _solve_on_curve(p, condition, guess, NewtonOptions(tol=1e-11, max_iter=30))


def _solve_on_curve(p, condition, guess, options: NewtonOptions):
    """The point (φ, l) of a Hopf curve where condition(φ, l) = 0: Newton on R = 0 together
    with it from guess; None where it fails."""
    r = newton(lambda u: np.array([_residual(p, *u), condition(u)]), None, guess, options)
    return tuple(float(v) for v in r.x) if r.converged and np.all(np.isfinite(r.x)) else None


def _trace_one_way(p, seed, direction, window, options, scale, closure):
    """Points (φ, l) from the seed along one direction, and how the branch ended."""
    problem = _PhaseProblem(p, window, closure, scale, start=np.asarray(seed, float))
    branch = continue_branch(problem, [seed[0]], seed[1], direction, options)
    pts = [tuple(pt.u) for pt in branch.points]
    if problem.closed:
        return pts, "loop"
    if branch.status in (Status.WINDOW, Status.STOPPED):
        exit_point = _window_exit(p, pts[-2], pts[-1], window) if len(pts) > 1 else None
        pts = pts[:-1] + ([exit_point] if exit_point is not None else [])
        return pts, "window"
    return pts, "failed" if branch.status != Status.MAX_POINTS else "max_points"


def phase_range(p: ModelParameters, window: Window) -> float:
    """The largest delay phase φ [rad] a root on the axis can have in the window (at v_min)."""
    top = max(linear.frequency_bound(p, l) for l in np.linspace(window.l_min, window.l_max, 7))
    return top * p.phase_length / window.v_min


def scan_starts(p: ModelParameters, window: Window, n_l_levels=25, n_phi_levels=400, phi_step=2e-3):
    """Roots (φ, l) of R on levels of l (scanned over φ with step phi_step) and on levels of φ
    (scanned over l): the starts of the curves. φ is scanned over (0, φ_max], φ_max being the
    phase of the highest frequency a root can have on the axis at v_min."""
    l_levels = np.linspace(window.l_min, window.l_max, n_l_levels)
    phi = np.arange(phi_step, phase_range(p, window) + phi_step, phi_step)
    starts = []
    res = linear.imaginary_axis_residual(p, phi[None, :], l_levels[:, None])[1]
    i, j = np.nonzero(np.sign(res[:, :-1]) * np.sign(res[:, 1:]) < 0)
    roots = bracketed_roots(lambda f, k: _residuals(p, f, l_levels[i[k]]), phi[j], phi[j + 1], xtol=1e-13, rtol=1e-13)
    starts += [(float(r), float(l_levels[a]), "l") for r, a in zip(roots, i, strict=True) if np.isfinite(r)]
    l_fine = np.linspace(window.l_min, window.l_max, 40 * n_l_levels)
    phi_levels = np.linspace(phi_step, phi[-1], n_phi_levels)
    res = linear.imaginary_axis_residual(p, phi_levels[:, None], l_fine[None, :])[1]
    i, j = np.nonzero(np.sign(res[:, :-1]) * np.sign(res[:, 1:]) < 0)
    roots = bracketed_roots(lambda x, k: _residuals(p, phi_levels[i[k]], x), l_fine[j], l_fine[j + 1], xtol=1e-14, rtol=1e-14)
    starts += [(float(phi_levels[a]), float(r), "phi") for r, a in zip(roots, i, strict=True) if np.isfinite(r)]
    keep = []
    for phi0, l0, level in starts:
        V, _ = speed_and_frequency(p, phi0, l0)
        if np.isfinite(V) and window.contains(float(V), l0):
            keep.append((phi0, l0, level))
    return keep


def _on_curve(p, start, curve_pts, tol=1e-7):
    """Does the traced polyline (rows φ, l) pass through the start (φ, l, level)? Where it
    crosses the start's level, the crossing is polished on R and compared with the start."""
    phi0, l0, level = start
    pts = np.asarray(curve_pts)
    k, other = (1, 0) if level == "l" else (0, 1)
    target = l0 if level == "l" else phi0
    value = pts[:, k] - target
    for i in np.flatnonzero(value[:-1] * value[1:] <= 0):
        if value[i] == value[i + 1]:
            continue
        frac = value[i] / (value[i] - value[i + 1])
        guess = pts[i, other] + frac * (pts[i + 1, other] - pts[i, other])
        polished = _polish_on_level(p, guess, l0, along_l=False) if level == "l" else _polish_on_level(p, phi0, guess, True)
        if polished is None:
            continue
        coord = polished[other]
        seed_coord = phi0 if level == "l" else l0
        if abs(coord - seed_coord) <= tol * max(1.0, abs(seed_coord)):
            return True
    return False


def trace_hopf_curves(p: ModelParameters, window: Window, step_max=0.2, max_points=3000, **scan) -> list[HopfCurve]:
    """Every Hopf curve that crosses a scan level inside the window, traced both ways from its
    first start to the window's edge (or closed). step_max: the largest step along a curve in
    the scaled (φ [rad], l / (window height / 30)) plane."""
    scale = np.array([1.0, (window.l_max - window.l_min) / 30.0])
    options = ContinuationOptions(
        step=0.02,
        step_min=1e-7,
        step_max=step_max,
        max_points=max_points,
        p_min=window.l_min,
        p_max=window.l_max,
        scale=tuple(scale),
        corners=False,
        max_turn=math.pi / 4,
        max_correction=0.9,
        newton=NewtonOptions(tol=1e-11, max_iter=10),
    )
    closure = 0.6 * step_max
    curves: list[HopfCurve] = []
    traced: list[np.ndarray] = []
    for start in scan_starts(p, window, **scan):
        if any(_on_curve(p, start, pts) for pts in traced):
            continue
        seed = start[:2]
        g = np.array(_gradient(p, *seed)) * scale  # normal in the scaled plane
        tangent = np.array([-g[1], g[0]]) * scale
        ahead, end_ahead = _trace_one_way(p, seed, tangent, window, options, scale, closure)
        if end_ahead == "loop":
            pts, ends = ahead + [ahead[0]], ("loop", "loop")
        else:
            behind, end_behind = _trace_one_way(p, seed, -tangent, window, options, scale, closure)
            pts, ends = behind[::-1] + ahead[1:], (end_behind, end_ahead)
        pts = np.asarray(pts, dtype=float)
        traced.append(pts)
        V, omega = speed_and_frequency(p, pts[:, 0], pts[:, 1])
        curves.append(HopfCurve(pts[:, 0], pts[:, 1], np.asarray(V), np.asarray(omega), ends))
    return curves


def crossings_at(p: ModelParameters, curves, l) -> list[tuple[float, float, int]]:
    """(V, ω, curve index) of every point where a curve crosses the level l, polished on R."""
    out = []
    for c_id, c in enumerate(curves):
        value = c.l - l
        for i in np.flatnonzero(value[:-1] * value[1:] <= 0):
            if value[i] == value[i + 1]:
                continue
            frac = value[i] / (value[i] - value[i + 1])
            polished = _polish_on_level(p, c.phi[i] + frac * (c.phi[i + 1] - c.phi[i]), l, along_l=False)
            if polished is None:
                continue
            V, omega = speed_and_frequency(p, *polished)
            if np.isfinite(V) and all(abs(V - o[0]) > 1e-9 * V or o[2] != c_id for o in out):
                out.append((float(V), float(omega), c_id))
    return sorted(out)


def crossings_at_speed(p: ModelParameters, curves, V: float) -> list[tuple[float, float, int]]:
    """(l, ω, curve index) of every point where a curve crosses the speed V [m/s]: Newton on
    R(φ, l) = 0 together with V(φ, l) = V from the chord's crossing (codimension one)."""

    def at_speed(u):
        return float(speed_and_frequency(p, *u)[0]) - V

    out = []
    for c_id, c in enumerate(curves):
        value = np.asarray(c.V) - V
        for i in np.flatnonzero(value[:-1] * value[1:] <= 0):
            if value[i] == value[i + 1]:
                continue
            frac = value[i] / (value[i] - value[i + 1])
            guess = [c.phi[i] + frac * (c.phi[i + 1] - c.phi[i]), c.l[i] + frac * (c.l[i + 1] - c.l[i])]
            found = _solve_on_curve(p, at_speed, guess, NewtonOptions(tol=1e-11, step_tol=1e-13, max_iter=30))
            if found is None:
                continue
            level = found[1]
            omega = float(speed_and_frequency(p, *found)[1])
            if all(abs(level - o[0]) > 1e-9 * max(abs(level), 1e-9) or o[2] != c_id for o in out):
                out.append((level, omega, c_id))
    return sorted(out)


def _segment_intersections(a: np.ndarray, b: np.ndarray, same: bool):
    """(i, j, s, t) for segments a[i]→a[i+1] and b[j]→b[j+1] (rows (x, y)) that cross at
    a[i] + s (a[i+1] - a[i]); same: a and b are one polyline (neighbouring segments skipped)."""
    out = []
    da, db = np.diff(a, axis=0), np.diff(b, axis=0)
    a_lo, a_hi = np.minimum(a[:-1], a[1:]), np.maximum(a[:-1], a[1:])
    b_lo, b_hi = np.minimum(b[:-1], b[1:]), np.maximum(b[:-1], b[1:])
    pairs = []  # the pairs whose bounding boxes overlap, by i then j (blocks of rows: bounded memory)
    for start in range(0, len(da), 256):
        rows = slice(start, start + 256)
        overlap = np.all((b_hi[None, :, :] >= a_lo[rows, None, :]) & (b_lo[None, :, :] <= a_hi[rows, None, :]), axis=2)
        pairs += [(start + int(i), int(j)) for i, j in zip(*np.nonzero(overlap), strict=True)]
    for i, j in pairs:
        if same and abs(j - i) <= 1:
            continue
        M = np.array([da[i], -db[j]]).T
        det = np.linalg.det(M)
        if abs(det) < 1e-300:
            continue
        s, t = np.linalg.solve(M, b[j] - a[i])
        if 0 <= s < 1 and 0 <= t < 1 and (not same or j > i):
            out.append((i, j, float(s), float(t)))
    return out


def hopf_hopf_points(p: ModelParameters, curves) -> list[dict]:
    """Points where two Hopf curves (or two stretches of one) cross in (V, l): polished by
    Newton on R(φ1, l) = R(φ2, l) = 0, V(φ1, l) = V(φ2, l)."""
    out = []
    for ia, ca in enumerate(curves):
        for ib in range(ia, len(curves)):
            cb = curves[ib]
            xa = np.column_stack([ca.V, ca.l / 0.1])
            xb = np.column_stack([cb.V, cb.l / 0.1])
            for i, j, s, t in _segment_intersections(xa, xb, same=ia == ib):
                phi1 = ca.phi[i] + s * (ca.phi[i + 1] - ca.phi[i])
                phi2 = cb.phi[j] + t * (cb.phi[j + 1] - cb.phi[j])
                l0 = ca.l[i] + s * (ca.l[i + 1] - ca.l[i])

                def F(u):
                    V1 = speed_and_frequency(p, u[0], u[2])[0]
                    V2 = speed_and_frequency(p, u[1], u[2])[0]
                    return np.array([_residual(p, u[0], u[2]), _residual(p, u[1], u[2]), float(V1 - V2)])

                r = newton(F, None, np.array([phi1, phi2, l0]), NewtonOptions(tol=1e-11, max_iter=30))
                if not r.converged or abs(r.x[0] - r.x[1]) < 1e-6:
                    continue
                V, omega = speed_and_frequency(p, r.x[0], r.x[2])
                _, omega2 = speed_and_frequency(p, r.x[1], r.x[2])
                out.append(
                    dict(
                        kind="hopf_hopf",
                        V=float(V),
                        l=float(r.x[2]),
                        omega=float(omega),
                        omega_2=float(omega2),
                        curve_id=ia,
                        curve_id_2=ib,
                    )
                )
    return out


def neutral_line_points(p: ModelParameters, curves) -> list[dict]:
    """Without joint damping: the points where a Hopf curve meets the model's neutral line
    (`neutral_line`: l = a for the brush; in the (V, l) plane only)."""
    if isinstance(p, ParameterPlane) or p.b_t > 0 or neutral_line(p) is None:
        return []
    l = neutral_line(p)[0]
    return [
        dict(kind="neutral_line", V=V, l=l, omega=omega, omega_2=np.nan, curve_id=c, curve_id_2=-1)
        for V, omega, c in crossings_at(p, curves, l)
    ]


def _point_between(p, curve: HopfCurve, i: int, s: float):
    """The curve's point (φ, l) at the fraction s of its chord i → i+1, projected onto R = 0
    normal to the chord."""
    a = np.array([curve.phi[i], curve.l[i]])
    b = np.array([curve.phi[i + 1], curve.l[i + 1]])
    guess, chord = a + s * (b - a), b - a
    r = newton(
        lambda u: np.array([_residual(p, *u), float(chord @ (u - guess))]), None, guess, NewtonOptions(tol=1e-11, max_iter=30)
    )
    return tuple(float(v) for v in r.x) if r.converged else None


def degenerate_hopf_points(
    p: ModelParameters, curve: HopfCurve, curve_id: int, delta, iterations=30, tol=1e-9, changes=None
) -> list[dict]:
    """Where δ (the array `curve.data['delta']`, one value per point) changes sign along the
    curve: located by the Illinois regula falsi on δ along the chord between the two points,
    delta(V, l, ω) giving δ at a polished point. changes: the chords (indices i: between
    points i and i + 1) to search, by default every one where δ changes sign."""
    d = np.asarray(curve.data["delta"], float)
    out = []
    for i in sign_changes(d) if changes is None else changes:
        s0, s1, f0, f1 = 0.0, 1.0, d[i], d[i + 1]
        best = None
        for _ in range(iterations):
            s = s1 - f1 * (s1 - s0) / (f1 - f0)
            pt = _point_between(p, curve, int(i), s)
            if pt is None:
                break
            V, omega = speed_and_frequency(p, *pt)
            f = delta(float(V), pt[1], float(omega))
            best = (float(V), pt[1], float(omega), s)
            if f == 0 or abs(s1 - s0) < tol:
                break
            if np.sign(f) == np.sign(f1):
                s1, f1 = s, f
                f0 /= 2.0
            else:
                s0, f0 = s, f
                f1 /= 2.0
        if best is not None:
            out.append(
                dict(
                    kind="degenerate_hopf", V=best[0], l=best[1], omega=best[2], omega_2=np.nan, curve_id=curve_id, curve_id_2=-1
                )
            )
    return out


def _turning(xy: np.ndarray) -> np.ndarray:
    """The angle [rad] between the chords on either side of each point of the polyline xy
    (0 at its ends)."""
    d = np.diff(xy, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs(np.angle(np.exp(1j * np.diff(heading))))
    return np.concatenate([[0.0], turn, [0.0]])


def resample(curve: HopfCurve, max_gap: float, p: ModelParameters, max_sag: float = np.inf) -> HopfCurve:
    """The curve with points added (projected onto R = 0) where a chord strays from the curve
    by more than max_sag, or two neighbours are further apart than max_gap, in
    (V / (m/s), l / 0.1 m): so that a figure of it, and a polygon bounded by it, is smooth.
    A chord of length h turning by θ (the larger turning at its two ends, on an arc: h κ)
    strays by about h θ / 8; cut into n pieces, by that over n²."""
    xy = np.column_stack([curve.V, curve.l / 0.1])
    turn = _turning(xy)
    phi, l = [curve.phi[0]], [curve.l[0]]
    for i in range(len(curve.phi) - 1):
        gap = math.hypot(*(xy[i + 1] - xy[i]))
        sag = gap * max(turn[i], turn[i + 1]) / 8
        n = max(math.ceil(gap / max_gap), math.ceil(math.sqrt(sag / max_sag))) if np.isfinite(gap + sag) else 1
        for k in range(1, n):
            pt = _point_between(p, curve, i, k / n)
            if pt is not None:
                phi.append(pt[0])
                l.append(pt[1])
        phi.append(curve.phi[i + 1])
        l.append(curve.l[i + 1])
    phi, l = np.array(phi), np.array(l)
    V, omega = speed_and_frequency(p, phi, l)
    return HopfCurve(phi, l, np.asarray(V), np.asarray(omega), curve.ends)


TIP_FD = 1e-5  # relative step of ∂R/∂φ in the tips' fold condition (differenced once more by Newton)


def tongue_tips(p: ModelParameters, curves, tol=1e-10) -> list[dict]:
    """The extremes of the second coordinate along each curve (a tongue's tip: the largest or
    smallest l, or a plane's parameter, with a root pair on the axis): every interior local
    extreme of the traced polyline, solved by Newton on the fold condition R(φ, l) = 0,
    ∂R/∂φ(φ, l) = 0 of the curve in l (∂R/∂φ by a central difference). Rows: kind 'max' or
    'min', V, l, ω, φ, curve_id."""

    def fold(x):
        phi, l = x
        return np.array([_residual(p, phi, l), _d_phi(p, phi, l, TIP_FD)])

    out = []
    for c_id, c in enumerate(curves):
        l = np.asarray(c.l)
        for i in range(1, l.size - 1):
            kind = "max" if l[i] >= l[i - 1] and l[i] > l[i + 1] else "min" if l[i] <= l[i - 1] and l[i] < l[i + 1] else None
            if kind is None:
                continue
            r = newton(fold, None, [c.phi[i], l[i]], NewtonOptions(tol=tol, step_tol=1e-11, max_iter=30))
            if not r.converged:
                continue
            phi, level = (float(v) for v in r.x)
            if any(t["curve_id"] == c_id and abs(t["phi"] - phi) < 1e-8 * max(1.0, abs(phi)) for t in out):
                continue  # a zigzag of the polyline next to a tip found already
            near = l[max(i - 3, 0) : i + 4]
            kind = "max" if np.mean(near) <= level else "min"
            V, omega = speed_and_frequency(p, phi, level)
            out.append(dict(kind=kind, V=float(V), l=level, omega=float(omega), phi=phi, curve_id=c_id))
    return out
