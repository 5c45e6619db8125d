"""Limit-cycle branches along sections of fixed caster length: branch switching at Hopf points
(a small cycle on the predicted cone) and pseudo-arclength continuation in V.

Each section starts a branch at every Hopf point not yet reached by an earlier branch and
follows it until it returns to a Hopf point, leaves the speed window, or ends; on worker
processes, a section's branches are followed side by side (`_sections_side_by_side`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import pandas as pd

from ..config import ContinuationSettings, HopfSettings
from ..executor import Executor
from ..model import hopf, linear
from ..model.orbit import OrbitProblem, state_names
from ..model.parameters import ModelParameters
from ..numerics import continuation as cont
from ..numerics.collocation import PeriodicMesh
from ..numerics.linking import link_nearest
from ..numerics.newton import NewtonOptions


class BranchKind(StrEnum):
    """What a point of a section's branch is (the `kind` column of branches.parquet)."""

    HOPF = "hopf"  # where it starts, or where it returns to a Hopf point
    REGULAR = "regular"
    FOLD = "fold"  # V turns (smooth, or at a kink: `smooth` False)
    KINK = "kink"  # a corner of the branch, V goes on
    WINDOW = "window"  # it left the speed window there
    END = "end"  # Newton failed
    JOINED = "joined"  # it reached cycles an earlier branch of the section holds (`joined_to`)


KIND = {
    cont.PointKind.START: BranchKind.HOPF,
    cont.PointKind.REGULAR: BranchKind.REGULAR,
    cont.PointKind.FOLD: BranchKind.FOLD,
    cont.PointKind.KINK: BranchKind.KINK,
    cont.PointKind.STOP: BranchKind.HOPF,
    cont.PointKind.BOUNDARY: BranchKind.WINDOW,
    cont.PointKind.END: BranchKind.END,
}
BRANCH_COLUMNS = [
    "l",
    "branch_id",
    "point",
    "V",
    "T",
    "psi_max",
    "kind",  # hopf, regular, fold, kink (a corner of the branch), window (left it), end (failed)
    "smooth",  # False at a kink, and at a non-smooth fold (the branch turns in V at a kink)
    "newton_iterations",
    "residual",
    "converged",
    "hopf_start",  # criticality (sub, super) of the Hopf point the branch started from
    "hopf_end",  # that of the Hopf point it returned to, or "" if it did not
    "V_hopf_start",  # the speed of the Hopf point it started from [m/s]
    "V_hopf_end",  # that of the Hopf point it returned to, nan if it did not
    "joined_to",  # the earlier branch whose cycles it reached (kind joined), -1 if none
]


def section_lengths(s: ContinuationSettings) -> list[float]:
    """The sections' caster lengths [m]: the explicit list, else n_sections evenly in [l_min, l_max]."""
    if s.caster_lengths:
        return [float(v) for v in s.caster_lengths]
    return [float(v) for v in np.linspace(s.l_min, s.l_max, s.n_sections)]


def hopf_points_at(p: ModelParameters, l: float, table: pd.DataFrame | None, s: ContinuationSettings, hs: HopfSettings):
    """Hopf points (V, ω, cone_slope, criticality) at caster length l in the window: the Hopf
    stage's rows where it has that l, else evaluated here with the same Hopf settings."""
    if table is not None:
        rows = table[np.isclose(table["l"], l, rtol=0, atol=1e-12)]
        if len(rows):
            rows = rows[(rows["V"] >= s.v_min) & (rows["V"] <= s.v_max)]
            return [(r.V, r.omega, r.cone_slope, r.criticality) for r in rows.itertuples() if np.isfinite(r.cone_slope)]
    out = []
    for V, w in linear.exact_boundaries(p, l, s.v_min, s.v_max):
        _, delta, cone = hopf.hopf_quantities(p, V, l, w, hs.amplitude, hs.tips_per_patch)
        if delta != 0:
            out.append((V, w, cone, hopf.criticality(delta, hs.neutral_tol)))
    return out


@dataclass
class HopfBranchProblem:
    """The continuation problem of one branch (`numerics.continuation` protocol): the orbit's
    zero problem in (u, V), recording T and ψ_max, stopping when the amplitude is back below
    stop_amplitude (at a Hopf point)."""

    orbit: OrbitProblem
    stop_amplitude: float

    def residual(self, u, V):
        return self.orbit.residual(u, V)

    def jacobian(self, u, V):
        return self.orbit.jacobian(u, V)

    def record(self, u, V):
        return {"T": float(u[-1]), "psi_max": self.orbit.amplitude(u)}

    def stop(self, u, V):
        return self.orbit.amplitude(u) < self.stop_amplitude

    def crossed(self, u_old, u_new):
        """The orbit turned into its mirror image (ψ → -ψ) between two points: the branch
        passed through zero amplitude, its Hopf point, in one step."""
        _, psi_old, _ = self.orbit.split(u_old)
        _, psi_new, _ = self.orbit.split(u_new)
        return float(np.dot(psi_old, psi_new)) < 0.0


def follow_branch(problem: OrbitProblem, V_cr, omega, cone_slope, s: ContinuationSettings, max_dV=math.inf):
    """The branch from one Hopf point (a cont.Branch), or None if its first cycle fails.

    The first cycle is sought on the cone at amplitude start_amplitude, then at 1/2, 1/4 and 2
    times it: where the branch bends away from its cone soon (narrow lobes), Newton can fall
    onto the trivial solution (ψ ≡ 0 solves the collocation for any T), which is no start.
    A start that the cone would put beyond max_dV (half way to the next Hopf point) is moved to
    a quarter of max_dV (its amplitude lowered to 0.25 |cone_slope| max_dV): at a lobe's tip
    the branch joins two Hopf points a few hundredths of a m/s apart and its cycles stay below
    start_amplitude; a start far out on the cone found one cycle and no step, or only the part
    of the branch beyond it. The arclength metric keeps the unlowered amplitude's scale."""
    for r_scale in s.start_amplitude * np.array([1.0, 0.5, 0.25, 2.0]):
        r0 = r_scale if r_scale <= abs(cone_slope) * max_dV else 0.25 * abs(cone_slope) * max_dV
        V0 = V_cr + r0 / cone_slope
        guess = problem.guess(r0, omega, V0)
        u0, ok = problem.solve(V0, guess, max_iter=15)
        if ok and problem.amplitude(u0) >= 0.5 * r0:
            break
    else:
        return None
    scale = np.append(problem.scale(r_scale, u0[-1], guess * (r_scale / r0)), 0.05)
    opts = cont.ContinuationOptions(
        step=s.step,
        step_max=s.step_max,
        step_min=s.step_min,
        max_points=s.max_points,
        p_min=s.v_min,
        p_max=s.v_max,
        max_dp=max_dV,
        scale=scale,
        newton=NewtonOptions(tol=s.newton_tol, max_iter=s.newton_max_iter, stall=2),
    )
    # the branch starts at u0 and moves to larger amplitudes first, away from the Hopf point: the
    # first cycle scaled up (its own shape: against a sinusoid's guess the cycle's difference in
    # shape could outweigh the amplitude's, and pick the way back to the Hopf point) with V
    # moved along the cone
    away = np.append(0.2 * u0[:-1], [0.0, 0.2 * problem.amplitude(u0) / cone_slope])
    return cont.continue_branch(HopfBranchProblem(problem, 0.5 * r0), u0, V0, away, opts)


def step_limit(speeds: np.ndarray, V_cr: float) -> float:
    """The most a continuation step may move V [m/s] on the branch from the Hopf point V_cr:
    half the smaller gap to the section's neighbouring Hopf points (speeds, sorted). In the
    undamped chessboard neighbouring lobes' branches lie 0.01-0.03 m/s apart, and a long step
    landed on the next lobe's branch (l = 0.239 m: 0.203 to 0.280 m/s in one step)."""
    gaps = np.abs(speeds - V_cr)
    gaps = gaps[gaps > 1e-9]
    return 0.5 * float(gaps.min()) if gaps.size else math.inf


@dataclass(frozen=True)
class SectionTask:
    """All branches at one caster length l [m], from its Hopf points (V, ω, cone slope, criticality)."""

    params: ModelParameters
    l: float
    points: tuple
    settings: ContinuationSettings


@dataclass(frozen=True)
class TracedBranch:
    """One branch's tables (branch rows without branch_id and hopf_end, its orbits without
    branch_id) and where it ended: returned to a Hopf point (stopped) at speed V_end."""

    stopped: bool
    V_end: float
    rows: list
    orbits: pd.DataFrame


def _problem(task: SectionTask) -> OrbitProblem:
    s = task.settings
    return OrbitProblem(task.params, task.l, PeriodicMesh(s.intervals, s.degree), jacobian_method=s.jacobian)


def _traced(task: SectionTask, problem: OrbitProblem, h: int) -> TracedBranch | None:
    """The branch from the section's Hopf point h, or None if its first cycle fails."""
    V_cr, omega, slope, crit = task.points[h]
    speeds = np.sort([pt[0] for pt in task.points])
    branch = follow_branch(problem, V_cr, omega, slope, task.settings, step_limit(speeds, V_cr))
    if branch is None:
        return None
    theta = problem.mesh.points
    rows, frames = [], []
    for k, pt in enumerate(branch.points):
        _, psi, T = problem.split(pt.x)
        rows.append(
            dict(
                l=task.l,
                point=k,
                V=pt.p,
                T=T,
                psi_max=float(np.max(np.abs(psi))),
                kind=str(KIND[pt.kind]),
                smooth=bool(pt.smooth),
                newton_iterations=pt.newton_iterations,
                residual=pt.residual,
                converged=bool(np.isfinite(pt.residual) and pt.residual < 1e-6),
                hopf_start=crit,
                V_hopf_start=float(V_cr),
            )
        )
        frames.append(pd.DataFrame(dict(l=task.l, branch_id=-1, point=k, t=theta * T) | problem.columns(pt.x)))
    stopped = branch.status == cont.Status.STOPPED
    return TracedBranch(stopped, float(branch.points[-1].p), rows, pd.concat(frames, ignore_index=True))


def branch_from(item: tuple[SectionTask, int]) -> TracedBranch | None:
    """`_traced` for item = (section task, Hopf point h): one branch, on a worker."""
    task, h = item
    return _traced(task, _problem(task), h)


class _NotTraced(Exception):
    """A branch that the branches given beforehand lack."""


def _in_order(points, branch_at):
    """(branch, criticality of the Hopf point it returned to or "", that point's speed or nan)
    of a section's branches in order: one from every Hopf point h that no earlier branch
    returned to; branch_at(h) gives it (a TracedBranch, or None where its first cycle failed)."""
    covered = np.zeros(len(points), dtype=bool)
    for h in range(len(points)):
        if covered[h]:
            continue
        covered[h] = True
        branch = branch_at(h)
        if branch is None:
            continue
        end, V_end = "", math.nan
        if branch.stopped:  # returned to a Hopf point: do not start there again
            nearest = min(range(len(points)), key=lambda i: abs(points[i][0] - branch.V_end))
            end, V_end = points[nearest][3], float(points[nearest][0])
            covered[nearest] = True  # (a branch may also return to the point it left)
        yield branch, end, V_end


def continue_section(task: SectionTask, traced: dict | None = None):
    """All branches at one caster length: (branch rows, orbit frames). traced: branches
    already followed (`branch_from`), by Hopf point; the others are followed here."""
    traced, problem = dict(traced or {}), None

    def branch_at(h):
        nonlocal problem
        if h not in traced:
            problem = problem or _problem(task)
            traced[h] = _traced(task, problem, h)
        return traced[h]

    branch_rows, orbit_frames, earlier = [], [], []
    for bid, (branch, end, V_end) in enumerate(_in_order(task.points, branch_at)):
        rows, orbits, joined = branch.rows, branch.orbits, -1
        cut = _joins(rows, earlier)
        if cut is not None:  # it retraces an earlier branch from point k on: it ends there
            (k, joined), end, V_end = cut, "", math.nan
            if joined == len(earlier):  # onto itself: the turn before is a corner not passed
                k = turned_back_at(rows, k)
            rows = [dict(r) for r in rows[: k + 1]]
            rows[-1]["kind"] = str(BranchKind.JOINED)
            orbits = orbits[orbits["point"] <= k]
        branch_rows += [r | dict(branch_id=bid, hopf_end=end, V_hopf_end=V_end, joined_to=joined) for r in rows]
        orbit_frames.append(orbits.assign(branch_id=bid))
        earlier.append(rows)
    return branch_rows, orbit_frames


def turned_back_at(rows: list, k: int, within: int = 10) -> int:
    """Where a branch that retraces its own cycles from point k on turned back: the last fold
    at a kink (`smooth` False) in the `within` points before k, else k. Such a turn is a corner
    the continuation did not pass (the cycles on both sides are the same ones), not a fold:
    the branch ends there, and no stability changes at it."""
    for i in range(k, max(k - within, 0) - 1, -1):
        if rows[i]["kind"] == BranchKind.FOLD and not rows[i].get("smooth", True):
            return i
    return k


def _joins(rows: list, earlier: list, tol=0.1, behind=3, run=5) -> tuple[int, int] | None:
    """(k, j): the first point k of a branch (rows) from which it runs on cycles it or an
    earlier branch of its section holds: `run` consecutive points on the polyline in (V, T,
    ψ_max), each coordinate scaled by the section's spread, of the earlier branch j (j =
    len(earlier): its own points up to `behind` before, a branch turned back onto itself at a
    corner), each within tol of the length of the polyline's nearest segment (its chord error
    where the branch bends; the solution curve is the same, the steps are not). A shorter
    stretch is no retrace: at a kink a branch may step back and forth a little and then go
    on. None if it never does."""
    if len(rows) < 3:
        return None
    pts = lambda rs: np.array([(r["V"], r["T"], r["psi_max"]) for r in rs])  # noqa: E731
    own = pts(rows)
    others = [pts(rs) for rs in earlier]
    spread = np.ptp(np.vstack([own, *others]), axis=0)
    spread[spread == 0] = 1.0
    own = own / spread
    others = [o / spread for o in others]

    def on(k):  # the branches point k lies on
        hit = {j for j, o in enumerate(others) if len(o) > 1 and _on_polyline(own[k], o, tol)}
        if k > behind + 1 and _on_polyline(own[k], own[: k - behind], tol):
            hit.add(len(others))
        return hit

    streak: dict[int, int] = {}  # branch j: consecutive points on it so far
    for k in range(1, len(own)):
        now = on(k)
        streak = {j: streak.get(j, 0) + 1 for j in now}
        done = [j for j, n in streak.items() if n >= run]
        if done:
            return k - run + 1, min(done)
    return None


def needs_more(task: SectionTask, traced: dict) -> bool:
    """Whether the section needs a branch that `traced` lacks (`continue_section`'s order)."""

    def branch_at(h):
        if h not in traced:
            raise _NotTraced
        return traced[h]

    try:
        for _ in _in_order(task.points, branch_at):
            pass
    except _NotTraced:
        return True
    return False


def _section_task(item):
    return continue_section(*item)


def _sections_side_by_side(tasks: list[SectionTask], executor: Executor) -> list:
    """continue_section of every task, the branches of one section on several workers: first
    from every other Hopf point of each section (0, 2, ...: a lobe's branch usually joins its
    two Hopf points, so these are the ones not reached by an earlier branch), then each
    section completed (on a worker where it needs more branches). The same tables as one
    task per section."""
    items = [(k, h) for k, t in enumerate(tasks) for h in range(0, len(t.points), 2)]
    # dearest first: sections with more Hopf points, then slower points (more tips in the patch)
    done = executor.map(
        branch_from,
        [(tasks[k], h) for k, h in items],
        "sections",
        cost=lambda it: (len(it[0].points), -it[0].points[it[1]][0]),
    )
    traced = [{} for _ in tasks]
    for (k, h), branch in zip(items, done, strict=True):
        traced[k][h] = branch
    more = [k for k, t in enumerate(tasks) if needs_more(t, traced[k])]
    completed = dict(zip(more, executor.map(_section_task, [(tasks[k], traced[k]) for k in more], "sections"), strict=True))
    return [completed[k] if k in completed else continue_section(t, traced[k]) for k, t in enumerate(tasks)]


def link_folds(folds: pd.DataFrame, sections=(), max_rel_dv=0.1) -> np.ndarray:
    """fold ids joining fold points of neighbouring sections, nearest in (V, ψ_max). sections:
    every section's caster length [m]; a fold curve ends at a section without a fold near it
    (it is not linked across one)."""
    V, psi, ls = folds["V"].to_numpy(), folds["psi_max"].to_numpy(), folds["l"].to_numpy()
    levels = np.sort(np.asarray(sections, dtype=float))

    def cost(row, last):
        if np.any((levels > ls[last]) & (levels < ls[row])):
            return None
        dv = abs(V[row] / V[last] - 1)
        return dv + abs(psi[row] / psi[last] - 1) if dv < max_rel_dv else None

    return link_nearest(ls, cost)


def _on_polyline(w, points, tol) -> bool:
    """Whether w lies within tol × (a segment's length) + 1e-9 of some segment of the polyline."""
    distance, length = cont.segment_distances(w, points)
    return bool(np.any(distance <= tol * length + 1e-9))


def compute_continuation(p, hopf_table, s: ContinuationSettings, hs: HopfSettings, executor: Executor | None = None):
    """(branches, orbits, folds) DataFrames for the sections of `s`. Pure: no files.
    hopf_table: the Hopf stage's rows (None: Hopf points evaluated at every section)."""
    executor = executor or Executor()
    tasks = [SectionTask(p, l, tuple(hopf_points_at(p, l, hopf_table, s, hs)), s) for l in section_lengths(s)]
    if executor.pooled and any(len(t.points) > 2 for t in tasks):  # a section with several branches
        parts = _sections_side_by_side(tasks, executor)
    else:  # dearest first: more Hopf points (branches), then slower ones (more tips in the patch)
        parts = executor.map(
            continue_section, tasks, "sections", cost=lambda t: (len(t.points), -min((pt[0] for pt in t.points), default=0))
        )
    branches = pd.DataFrame([r for part in parts for r in part[0]], columns=BRANCH_COLUMNS)
    orbit_frames = [f for part in parts for f in part[1]]
    orbits = (
        pd.concat(orbit_frames, ignore_index=True)
        if orbit_frames
        else pd.DataFrame(columns=["l", "branch_id", "point", "t", "psi", "Omega", *state_names(p)])
    )
    if state_names(p):
        orbits.attrs["units"] = dict(p.state_units)
    folds = branches[branches["kind"] == BranchKind.FOLD][["l", "V", "psi_max", "smooth"]].reset_index(drop=True)
    folds["fold_id"] = link_folds(folds, [t.l for t in tasks])
    return branches, orbits, folds
