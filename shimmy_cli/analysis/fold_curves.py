"""Fold-of-cycles curves in (V, l), continued from the sections' folds (in a parameter plane
(V, p) the same, l read as p: `model.plane`; distances in the scaled plane of `plane.axis_unit`).

From every section fold at a kink (`model.kink_folds`), the kink condition is continued in
(u, V, l) both ways, to the window, to a small cycle, or to the switch where the fold turns
smooth; from a switch, the smooth fold is followed by a predictor along the curve and the
turning point of the cycles on the line normal to it, to the degenerate Hopf point (the fold
cycle shrinks to nothing) or the window; where that turning point is a corner at which the
kink condition holds and the branch turns, the kink condition takes over again. A section
fold that lies on a curve already traced starts none. A degenerate Hopf point that no curve
reaches gets a section of its own, DH_OFFSET into its subcritical side, whose folds start
curves: so a fold curve that no section crosses is found too.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from ..config import ContinuationSettings, FoldCurveSettings, HopfSettings
from ..executor import Executor
from ..model import kink_folds as fc
from ..model.kink_folds import FoldKind, FoldPoint
from ..model.parameters import ModelParameters
from ..model.plane import axis_unit, coordinate
from ..numerics import continuation as cont
from ..numerics.collocation import PeriodicMesh
from ..numerics.newton import NewtonOptions
from .branches import BranchKind, compute_continuation

DH_OFFSET = 1.0  # scaled (0.01 m in l) from a degenerate Hopf point into its subcritical side: a section to start its fold curve
REACHED = 0.5  # scaled plane (V / 0.05 m/s, l / 0.01 m): a fold curve this close to a degenerate Hopf point reaches it
COLUMNS = ["curve_id", "point", "V", "l", "T", "psi_max", "smooth", "kind", "newton_iterations", "residual"]
SAME_FOLD = 1e-3  # relative in V: a section fold this close to a traced curve is on it
MAX_SWITCHES = 6  # from a smooth stretch's corner to the kink condition, along one half of a fold curve


def _section_folds(branches: pd.DataFrame, orbits: pd.DataFrame):
    """(l, V, u) of every fold point of the sections, u the orbit (Ω, ψ, T) on the mesh."""
    for row in branches[branches["kind"] == BranchKind.FOLD].itertuples():
        o = orbits[(orbits["l"] == row.l) & (orbits["branch_id"] == row.branch_id) & (orbits["point"] == row.point)]
        yield row.l, row.V, np.concatenate([o["Omega"].to_numpy(), o["psi"].to_numpy(), [row.T]])


def _on_traced(l, V, traced, tol=SAME_FOLD) -> bool:
    for pts in traced:
        ls, Vs = pts[:, 0], pts[:, 1]
        for i in np.flatnonzero((ls[:-1] - l) * (ls[1:] - l) <= 0):
            if ls[i] == ls[i + 1]:
                continue
            f = (l - ls[i]) / (ls[i + 1] - ls[i])
            if abs((Vs[i] + f * (Vs[i + 1] - Vs[i])) / V - 1) < tol:
                return True
    return False


def _smooth_options(fs: FoldCurveSettings) -> dict:
    return dict(step=fs.smooth_step, step_max=fs.smooth_step_max, max_points=fs.smooth_max_points)


@dataclass(frozen=True)
class FoldTask:
    """One section fold (l0 [m], V0 [m/s], its orbit u0) to continue as a fold curve."""

    params: ModelParameters
    settings: ContinuationSettings
    fold_settings: FoldCurveSettings
    l0: float
    V0: float
    u0: np.ndarray


def trace_way(task: FoldTask, way: float):
    """One half of the fold curve through a section fold, the way `way` (+1 or -1) in l from
    it: ("kink", points from the section fold onwards, the smooth stretch beyond a switch
    included), ("smooth", points after the section fold) where it is no fold at a kink, or
    (None, note) where it cannot be continued. Where a smooth stretch meets a corner at which
    the kink condition holds and the branch turns, the kink condition takes over again (at
    most MAX_SWITCHES times). Points (u, V, l, kind, newton iterations, residual, smooth).
    Both halves make the same choice (each solves the same start)."""
    p, s, fs, l0, V0, u0 = task.params, task.settings, task.fold_settings, task.l0, task.V0, task.u0
    orbit_set = fc.Orbits(p, PeriodicMesh(s.intervals, s.degree))
    N = orbit_set.mesh.size
    kinks = fc.has_kink_condition(p)
    x_split = fc.split_between_zones(p, u0, V0, l0, N) if kinks else None
    args = dict(orbits=orbit_set, x_split=x_split, v_min=s.v_min, v_max=s.v_max, stop_amplitude=fs.stop_amplitude)
    r0, T0 = float(np.max(np.abs(u0[N : 2 * N]))), float(u0[-1])
    scale = np.concatenate([np.full(N, r0 * 2 * np.pi / T0), np.full(N, r0), [T0], [0.05], [axis_unit(p)]])
    options = cont.ContinuationOptions(
        step=fs.kink_step,
        step_max=fs.kink_step_max,
        step_min=fs.kink_step_min,
        max_points=fs.kink_max_points,
        p_min=min([s.l_min, *(s.caster_lengths or ())]),  # the continuation's window in l
        p_max=max([s.l_max, *(s.caster_lengths or ())]),
        scale=scale,
        corners=False,
        newton=NewtonOptions(tol=fs.kink_newton_tol, max_iter=fs.kink_newton_max_iter),
    )
    window = (s.v_min, s.v_max, options.p_min, options.p_max)
    switches = 0

    def smooth_from(u, V, l, heading):
        return fc.trace_smooth_fold(
            orbit_set, u, V, l, heading, fs.stop_amplitude, window, on_corner=kink_from if kinks else None, **_smooth_options(fs)
        )

    def onward(pts):
        """A kink stretch (its start first; non-smooth folds) with the smooth stretch beyond
        its switch, the start left out."""
        if pts[-1].kind == FoldKind.SWITCH:
            p1, p2 = pts[-2], pts[-1]
            pts = pts + smooth_from(p2.u, p2.V, p2.l, (p2.V - p1.V, p2.l - p1.l))
        return pts[1:]

    def kink_from(u, V, l, heading):
        """Where a corner of the smooth stretch is a fold at a kink, the kink condition
        continued from it (the same way in l) and whatever follows; None where it is not one
        or holds for no step (the smooth stretch goes on)."""
        nonlocal switches
        if switches >= MAX_SWITCHES or heading[1] == 0:
            return None
        kink_args = args | dict(x_split=fc.split_between_zones(p, u, V, l, N))
        pts, _ = fc.trace_kink_fold(kink_args, np.append(u, V), l, options, directions=(float(np.sign(heading[1])),))
        if pts is None or not any(pt.kind == FoldKind.FOLD for pt in pts):
            return None
        switches += 1
        return onward(pts)

    if kinks:
        pts, why = fc.trace_kink_fold(args, np.append(u0, V0), l0, options, directions=(way,))
    else:  # a tyre without the brush's kink condition: every fold by the tracer that takes corners
        pts, why = None, "no fold found beside it"
    if pts is None:  # not a fold at a kink: a smooth one, followed this way in l
        pts = smooth_from(u0, V0, l0, (0.0, way))
        if pts[-1].kind == FoldKind.END and len(pts) == 1:
            pts = []
        return ("smooth", pts) if pts else (None, f"fold at {coordinate(p, l0, 6)}, V = {V0:.6g} m/s: {why}")
    return "kink", [pts[0], *onward(pts)]


def joined(task: FoldTask, up, down):
    """(points, None) of the whole fold curve from its halves `trace_way` (task, +1) and
    (task, -1), ordered from the +1 end to the -1 end (smooth folds: the -1 end first); or
    (None, note) where neither half was continued."""
    (kind_up, up), (kind_down, down) = up, down
    if "kink" in (kind_up, kind_down):
        return up[::-1] + down[1:], None
    if kind_up is None and kind_down is None:
        return None, f"{down}, and no smooth fold beside it; not continued"
    start = FoldPoint(task.u0, task.V0, task.l0, FoldKind.FOLD, 0, np.nan, True)
    return (down if kind_down else [])[::-1] + [start] + (up if kind_up else []), None


def trace_from(tasks: list[FoldTask], executor: Executor) -> list:
    """[(points, None) of the fold curve through each section fold, both ways (`joined`), or
    (None, note) where it cannot be continued]: the halves side by side on the workers."""
    return _tracing(tasks, executor)()


def _tracing(tasks: list[FoldTask], executor: Executor):
    """`trace_from` started without waiting: the function that waits for it."""
    pending = executor.submit(_trace_half, [(task, way) for task in tasks for way in (1.0, -1.0)], "fold curves")

    def wait():
        halves = pending()
        return [joined(task, *halves[2 * k : 2 * k + 2]) for k, task in enumerate(tasks)]

    return wait


def _trace_half(item):
    return trace_way(*item)


def subcritical_section(hopf_curves: pd.DataFrame, dh, window, unit=0.01) -> float | None:
    """The caster length DH_OFFSET units (`plane.axis_unit`) from the degenerate Hopf point dh
    (a codim2 row) in l, towards the side of its Hopf curve where δ > 0 (there the fold curve
    born at dh runs beside the Hopf curve), or None if that leaves the window (v_min, v_max,
    l_min, l_max). Exactly that offset: the section does not move with the sampling of the
    Hopf curve."""
    c = hopf_curves[hopf_curves["curve_id"] == dh.curve_id].sort_values("point")
    V, l, delta = c["V"].to_numpy(), c["l"].to_numpy(), c["delta"].to_numpy()
    if len(V) < 3:
        return None
    offset = DH_OFFSET * unit
    i = int(np.argmin(np.hypot((V - dh.V) / 0.05, (l - dh.l) / unit)))
    for way in (1, -1):
        j = i + way
        while 0 <= j < len(V) and abs(l[j] - dh.l) < offset:
            j += way
        if 0 <= j < len(V) and delta[j] > 0:
            l_start = float(dh.l + np.copysign(offset, l[j] - dh.l))  # not the point's l: the curve's sampling
            inside = window[0] <= V[j] <= window[1] and window[2] <= l_start <= window[3]
            return l_start if inside else None
    return None


def _batch_section(starts):
    """The section whose folds are traced in parallel: the most folds apart (folds of one
    branch within SAME_FOLD of each other, where it zigzags in V, count once), then the
    fewest folds."""
    by_l: dict[float, list[float]] = {}
    for l0, V0, _ in starts:
        by_l.setdefault(l0, []).append(V0)

    def apart(Vs):
        Vs = np.sort(Vs)
        return 1 + int(np.sum(np.diff(Vs) > SAME_FOLD * Vs[1:])) if len(Vs) else 0

    return max(sorted(by_l), key=lambda l: (apart(by_l[l]), -len(by_l[l]))) if by_l else None


def _same_curve(a, b, share=0.8) -> bool:
    """Whether most points (l, V) of curve a lie on curve b (within 2 SAME_FOLD in V)."""
    hits = sum(_on_traced(l, V, [b], 2 * SAME_FOLD) for l, V in a)
    return hits >= share * len(a)


def _rank(pts):
    """Of two tracings of one curve, the one with more proper ends (window, small), then
    more points at kinks (the kink condition there is exact; the smooth corrector's minimum
    at a corner is within its tolerance only)."""
    return (sum(pts[k].kind in (FoldKind.WINDOW, FoldKind.SMALL) for k in (0, -1)), sum(not pt.smooth for pt in pts))


def _reached(dh, traced, unit) -> bool:
    return any(np.min(np.hypot((pts[:, 1] - dh.V) / 0.05, (pts[:, 0] - dh.l) / unit)) < REACHED for pts in traced)


def compute_fold_curves(
    p,
    branches,
    orbits,
    s: ContinuationSettings,
    fs: FoldCurveSettings,
    executor: Executor | None = None,
    hopf_curves: pd.DataFrame | None = None,
    codim2: pd.DataFrame | None = None,
    hs: HopfSettings | None = None,
) -> tuple[pd.DataFrame, list[str]]:
    """(fold_curves DataFrame, notes on the folds that start no curve). Pure.

    The folds of the section with the most folds apart (`_batch_section`) are continued in
    parallel (a curve traced twice, e.g. from two folds of a branch that zigzags, is kept once:
    the better tracing, `_rank`); every other fold only if no curve traced so far passes
    through it. Then, given the Hopf curves and codim2, from every degenerate Hopf point in
    the window that no curve reaches: a section DH_OFFSET into its subcritical side is
    continued (hs: the Hopf settings of its start) and its folds start curves. Each curve's
    two halves (either way in l from its fold) are traced side by side."""
    return start_fold_curves(p, branches, orbits, s, fs, executor, hopf_curves, codim2, hs)()


def start_fold_curves(p, branches, orbits, s, fs, executor=None, hopf_curves=None, codim2=None, hs=None):
    """`compute_fold_curves` started: the batch section's folds are handed to the workers at
    once; returns the function that waits for them, traces the rest and returns (table, notes)."""
    executor = executor or Executor()
    starts = list(_section_folds(branches, orbits))
    first = _batch_section(starts)
    batch = [FoldTask(p, s, fs, l0, V0, u0) for l0, V0, u0 in starts if l0 == first]
    pending = _tracing(batch, executor)
    return lambda: _assembled(p, s, fs, executor, starts, first, batch, pending(), hopf_curves, codim2, hs)


def _assembled(p, s, fs, executor, starts, first, batch, results, hopf_curves, codim2, hs):
    """compute_fold_curves' result from the batch section's curves (`results`)."""
    N = s.intervals * s.degree
    curves, traced, notes = [], [], []

    def keep(task, pts, note):
        if pts is None:
            notes.append(note)
            return
        new = np.array([(pt.l, pt.V) for pt in pts])
        if _on_traced(task.l0, task.V0, traced):
            return
        for k, old in enumerate(traced):  # the same curve from another fold of the batch
            if _same_curve(new, old) or _same_curve(old, new):
                if _rank(pts) > _rank(curves[k]):
                    curves[k], traced[k] = pts, new
                return
        curves.append(pts)
        traced.append(new)

    for task, (pts, note) in zip(batch, results, strict=True):
        keep(task, pts, note)
    for l0, V0, u0 in starts:
        if l0 != first and not _on_traced(l0, V0, traced):
            task = FoldTask(p, s, fs, l0, V0, u0)
            keep(task, *trace_from([task], executor)[0])
    if codim2 is not None and hopf_curves is not None and hs is not None:
        l_lo, l_hi = min([s.l_min, *(s.caster_lengths or ())]), max([s.l_max, *(s.caster_lengths or ())])
        for dh in codim2[codim2["kind"] == "degenerate_hopf"].itertuples():
            if not (s.v_min <= dh.V <= s.v_max and l_lo <= dh.l <= l_hi) or _reached(dh, traced, axis_unit(p)):
                continue
            l_start = subcritical_section(hopf_curves, dh, (s.v_min, s.v_max, l_lo, l_hi), axis_unit(p))
            if l_start is None:
                notes.append(
                    f"degenerate Hopf point at V = {dh.V:.6g} m/s, {coordinate(p, dh.l, 6)}: "
                    "its subcritical side leaves the window"
                )
                continue
            extra = replace(s, caster_lengths=(l_start,))
            more_branches, more_orbits, _ = compute_continuation(p, None, extra, hs, executor)
            found = False
            for l0, V0, u0 in _section_folds(more_branches, more_orbits):
                if not _on_traced(l0, V0, traced):
                    task = FoldTask(p, s, fs, l0, V0, u0)
                    keep(task, *trace_from([task], executor)[0])
                    found = True
            if not found:
                notes.append(
                    f"degenerate Hopf point at V = {dh.V:.6g} m/s, {coordinate(p, dh.l, 6)}: "
                    f"no new fold at {coordinate(p, l_start, 6)}"
                )
    rows = []
    for cid, pts in enumerate(curves):
        for k, pt in enumerate(pts):
            rows.append(
                dict(
                    curve_id=cid,
                    point=k,
                    V=float(pt.V),
                    l=float(pt.l),
                    T=float(pt.u[-1]),
                    psi_max=float(np.max(np.abs(pt.u[N : 2 * N]))),
                    smooth=bool(pt.smooth),
                    kind=str(pt.kind),
                    newton_iterations=int(pt.newton_iterations),
                    residual=float(pt.residual),
                )
            )
    return pd.DataFrame(rows, columns=COLUMNS), notes
