"""Stability of every limit cycle of a section, and the sections' nonlinear stability chart.

Three indicators per branch point:
- topology: a branch born at a supercritical Hopf point is stable there, at a subcritical one
  unstable (and unstable anyway if the rectilinear motion has another unstable mode there: the
  cycle inherits it); stability flips at every fold. Where a branch ends on another Hopf point
  the label it arrives with is checked against that point's criticality.
- Floquet: the largest non-trivial multiplier (floquet.parquet).
- simulation: the simulator started on the orbit with a small kick
  (`simulate.perturbation_factor`), on every point where topology and Floquet disagree, on
  both sides of every kink and on a sample of the others, fold points excepted (their cycle is
  neutral). It decides
  disagreements; it is undecided near 1.

The sections' nonlinear chart: V, l, domain (stable, unstable, bistable, two_stable_cycles),
the number of distinct stable cycles (compared by ψ_max, period and harmonic content), and a
note where two stable cycles were merged: `two_stable_cycles` is written only where the
simulator, started on each cycle, stays on different attractors. The branch checks: each
branch end on a Hopf point against that point's criticality.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from ..config import LabelSettings
from ..executor import Executor
from ..model import linear
from ..model import simulate as sim
from ..model.arrangement import domain_of
from ..model.orbit import orbit_states
from ..model.parameters import ModelParameters
from .branches import BranchKind

COLUMNS = [
    "l",
    "branch_id",
    "point",
    "stable_topology",
    "stable_floquet",
    "stable_simulation",
    "stable",
    "verdict_source",
]
CHART_COLUMNS = ["V", "l", "domain", "stable_cycles", "unstable_pairs"]
SECTION_CHART_COLUMNS = [*CHART_COLUMNS, "note"]  # note: why two stable cycles were merged
DOMAINS = ("stable", "unstable", "bistable", "two_stable_cycles")


def topology_labels(kinds, hopf_start: str, other_unstable: int) -> np.ndarray:
    """Stable flags along one branch (points in order): the start from the Hopf criticality,
    a flip after every fold point."""
    kinds = np.asarray(kinds)
    start = hopf_start == "super" and other_unstable == 0
    folds_before = np.concatenate([[0], np.cumsum(kinds[:-1] == BranchKind.FOLD)])
    return np.where(folds_before % 2 == 1, not start, start)


def other_unstable_pairs(pairs_at_point: int, criticality: str) -> int:
    """Unstable pairs of the rectilinear motion at a speed on the cycles' side of a Hopf point,
    the crossing pair left out (it is unstable there when the bifurcation is supercritical)."""
    return max(pairs_at_point - (criticality == "super"), 0)


def simulated_stable(p, V, l, psi, Omega, T, s: LabelSettings, states=None):
    """(verdict True/False/None, growth factor per period); states: the tyre's own on the
    orbit's mesh, where it has any."""
    # a factor more than ten margins from 1 after 8 periods is decided: the runs stop there
    f = sim.perturbation_factor(
        p,
        V,
        l,
        psi,
        Omega,
        T,
        periods=s.periods,
        substeps=s.substeps,
        kick=s.kick,
        decided_beyond=10 * s.margin,
        states=states,
    )
    if np.isnan(f):
        return None, f
    if f < 1 - s.margin:
        return True, f
    if f > 1 + s.margin:
        return False, f
    return None, f


def sample_points(labels: np.ndarray, per_stretch: int) -> list[int]:
    """Indices spread inside every stretch of equal labels (per_stretch of them)."""
    out, start = [], 0
    for k in range(1, len(labels) + 1):
        if k == len(labels) or labels[k] != labels[start]:
            n = k - start
            out += sorted({start + int((j + 1) * n / (per_stretch + 1)) for j in range(per_stretch)})
            start = k
    return out


def _stable_steps(b: pd.DataFrame, stable: np.ndarray) -> list[int]:
    """Indices i of the segments (i, i + 1) of one branch that are stable: both ends stable, or
    one stable and the other a fold (the end of the stable stretch)."""
    fold = b["kind"].to_numpy() == BranchKind.FOLD
    return [
        i
        for i in range(len(b) - 1)
        if (stable[i] and stable[i + 1]) or (stable[i] and fold[i + 1]) or (fold[i] and stable[i + 1])
    ]


def stable_segments(branches: pd.DataFrame, stable: np.ndarray) -> list[tuple[float, float]]:
    """(V_lo, V_hi) of every stable piece of branch at one caster length."""
    out = []
    for _, b in branches.assign(_stable=stable).groupby("branch_id"):
        V = b["V"].to_numpy()
        out += [(min(V[i], V[i + 1]), max(V[i], V[i + 1])) for i in _stable_steps(b, b["_stable"].to_numpy())]
    return out


def stable_pieces(branches: pd.DataFrame, stable: np.ndarray) -> list[tuple]:
    """(V0, V1, ψ_max0, ψ_max1, T0, T1, branch_id, point0, point1) of every stable piece of
    branch at one caster length [m/s, rad, s] (the segments of `stable_segments`, with their
    cycles' amplitude and period, and the branch points at their ends)."""
    out = []
    for bid, b in branches.assign(_stable=stable).groupby("branch_id"):
        V, amp, T = b["V"].to_numpy(), b["psi_max"].to_numpy(), b["T"].to_numpy()
        pt = b["point"].to_numpy() if "point" in b else np.arange(len(b))
        out += [
            (V[i], V[i + 1], amp[i], amp[i + 1], T[i], T[i + 1], bid, pt[i], pt[i + 1])
            for i in _stable_steps(b, b["_stable"].to_numpy())
        ]
    return out


# Two stable stretches at one speed whose ψ_max, period and harmonic content (`orbit_shape`)
# agree within these (relative) are one cycle: two branches that meet at a corner and go on
# together to one Hopf point share a stretch, a branch that zigzags in V covers a speed more
# than once, and a branch that retraced another's cycles carries them twice.
SAME_CYCLE_AMPLITUDE, SAME_CYCLE_PERIOD, SAME_CYCLE_SHAPE = 0.02, 5e-3, 0.02
SHAPE_HARMONICS = 6


def orbit_shape(psi) -> np.ndarray:
    """|c_k|, k = 1..6, the magnitudes of the Fourier coefficients of ψ over one period on its
    uniform mesh [rad]: the orbit's harmonic content, which neither the phase of the mesh's
    first point nor the mirror image ψ -> -ψ changes."""
    psi = np.asarray(psi, dtype=float)
    c = 2.0 * np.abs(np.fft.rfft(psi))[1 : SHAPE_HARMONICS + 1] / psi.size
    return np.pad(c, (0, SHAPE_HARMONICS - c.size))


def orbit_shapes(orbits: pd.DataFrame) -> dict:
    """`orbit_shape` of every orbit of one section, by (branch_id, point)."""
    groups = orbits.groupby(["branch_id", "point"], sort=False)
    return {(int(b), int(k)): orbit_shape(o["psi"].to_numpy()) for (b, k), o in groups}


def _same_cycle(one, other) -> bool:
    (amp, T, shape), (a, t, sh) = one[:3], other[:3]
    if abs(amp - a) > SAME_CYCLE_AMPLITUDE * max(amp, a) or abs(T - t) > SAME_CYCLE_PERIOD * max(T, t):
        return False
    if shape is None or sh is None:
        return True
    return bool(np.linalg.norm(shape - sh) <= SAME_CYCLE_SHAPE * max(np.linalg.norm(shape), np.linalg.norm(sh)))


def distinct_stable_cycles(branches: pd.DataFrame, stable: np.ndarray, V_grid: np.ndarray, shapes=None) -> list[list]:
    """The distinct stable limit cycles at each speed of V_grid, one section: per speed a list
    of (ψ_max, T, shape, branch_id, point), interpolated along the stable pieces, the point
    the branch point nearest in V. shapes: `orbit_shapes` of the section (None: cycles compared
    by ψ_max and T alone)."""
    found = [[] for _ in V_grid]
    for V0, V1, a0, a1, T0, T1, bid, p0, p1 in stable_pieces(branches, stable):
        at = np.flatnonzero((V_grid >= min(V0, V1)) & (V_grid < max(V0, V1)))
        s0, s1 = (None, None) if shapes is None else (shapes.get((int(bid), int(p0))), shapes.get((int(bid), int(p1))))
        for i in at:
            w = (V_grid[i] - V0) / (V1 - V0)
            shape = None if s0 is None or s1 is None else s0 + w * (s1 - s0)
            found[i].append((a0 + w * (a1 - a0), T0 + w * (T1 - T0), shape, int(bid), int(p0 if w < 0.5 else p1)))
    out = []
    for cycles in found:
        distinct = []
        for c in cycles:
            if not any(_same_cycle(c, d) for d in distinct):
                distinct.append(c)
        out.append(distinct)
    return out


def stable_cycle_count(branches: pd.DataFrame, stable: np.ndarray, V_grid: np.ndarray, shapes=None) -> np.ndarray:
    """Number of distinct stable limit cycles at each speed of V_grid, one section
    (`distinct_stable_cycles`)."""
    return np.array([len(c) for c in distinct_stable_cycles(branches, stable, V_grid, shapes)], dtype=int)


@dataclass(frozen=True)
class LabelTask:
    """One caster length l [m]: its branches, orbits and multipliers, the label settings and
    the speed window (v_min, v_max) [m/s] of the nonlinear chart."""

    params: ModelParameters
    l: float
    branches: pd.DataFrame
    orbits: pd.DataFrame
    floquet: pd.DataFrame
    settings: LabelSettings
    v_window: tuple
    pairs: tuple | None = None  # `_pair_counts` of the section, where already computed


@dataclass(frozen=True)
class Judgement:
    """One branch point for the simulation judge: the orbit (ψ, Ω on the mesh, period T [s],
    the tyre's own states q (n, N) where it has any) at towing speed V [m/s], caster length l [m]."""

    params: ModelParameters
    l: float
    branch_id: int
    point: int
    V: float
    T: float
    psi: np.ndarray
    Omega: np.ndarray
    settings: LabelSettings
    states: np.ndarray | None = None

    @property
    def key(self):
        return (self.l, self.branch_id, self.point)


def _judge(j: Judgement):
    """The simulator's verdict (True, False or None: undecided) on one branch point."""
    return simulated_stable(j.params, j.V, j.l, j.psi, j.Omega, j.T, j.settings, j.states)[0]


def _branch_indicators(task: LabelTask, branches: pd.DataFrame, pairs_start: dict):
    """Per branch of one section: (branch_id, its rows, topology labels, μ_max, Floquet labels,
    the indices of its points the simulator judges)."""
    s = task.settings
    fl = branches[["branch_id", "point"]].merge(task.floquet, on=["branch_id", "point"], how="left")
    out = []
    for bid, b in branches.groupby("branch_id"):
        crit = b["hopf_start"].iat[0]
        topo = topology_labels(b["kind"], crit, other_unstable_pairs(pairs_start[bid], crit))
        mu = fl.loc[b.index, "mu_max"].to_numpy()
        floq = np.where(np.isfinite(mu), mu < 1.0, np.nan)
        disagree = np.isfinite(mu) & (floq != topo)
        # A fold point carries a neutral cycle (a multiplier at 1, with μ - 1 ~ √(V - V_fold)
        # nearby): neither Floquet nor a simulated growth factor can decide it; topology labels it.
        kinds = b["kind"].to_numpy()
        at_fold = kinds == BranchKind.FOLD
        # both sides of every corner: stability may change there without a fold
        kink_sides = {j for k in np.flatnonzero(kinds == BranchKind.KINK) for j in (k - 1, k + 1) if 0 < j < len(b) - 1}
        judged = (set(np.flatnonzero(disagree)) | set(sample_points(topo, s.sample)) | kink_sides) - set(np.flatnonzero(at_fold))
        out.append((bid, b, topo, mu, floq, judged))
    return out


def _sorted_branches(task: LabelTask) -> pd.DataFrame:
    return task.branches.sort_values(["branch_id", "point"], ignore_index=True)


def _pair_counts(task: LabelTask, branches: pd.DataFrame):
    """Unstable pairs of the rectilinear motion on the chart's speeds V_grid and at each
    branch's first and last speed: (V_grid, on V_grid, {branch_id: at its start}, {...: end})
    (task.pairs where the task carries them)."""
    if task.pairs is not None:
        return task.pairs
    V_grid = np.linspace(*task.v_window, task.settings.n_v)
    ends = branches.groupby("branch_id")["V"].agg(["first", "last"])
    pairs = linear.unstable_pair_counts(task.params, task.l, np.concatenate([V_grid, ends["first"], ends["last"]]))
    n, m = V_grid.size, len(ends)
    start = dict(zip(ends.index, pairs[n : n + m], strict=True))
    return V_grid, pairs[:n], start, dict(zip(ends.index, pairs[n + m :], strict=True))


def section_judgements(task: LabelTask) -> list[Judgement]:
    """The branch points of one section that the simulator judges: every point where topology
    and Floquet disagree, both sides of every kink and `sample` per stretch of equal topology
    label, fold points excepted."""
    branches = _sorted_branches(task)
    if branches.empty:
        return []
    _, _, pairs_start, _ = _pair_counts(task, branches)
    orbit_groups = task.orbits.groupby(["branch_id", "point"], sort=False)
    out = []
    for bid, b, _, _, _, judged in _branch_indicators(task, branches, pairs_start):
        for k in sorted(judged):
            r = b.iloc[k]
            o = orbit_groups.get_group((bid, r["point"]))
            out.append(
                Judgement(
                    task.params,
                    task.l,
                    int(bid),
                    int(r["point"]),
                    float(r["V"]),
                    float(r["T"]),
                    o["psi"].to_numpy(),
                    o["Omega"].to_numpy(),
                    task.settings,
                    orbit_states(task.params, o),
                )
            )
    return out


def label_section(task: LabelTask, verdicts: dict):
    """(label rows, chart rows, branch-end checks) for one caster length; verdicts: the
    simulator's on the points of `section_judgements`, by (l, branch_id, point)."""
    l = task.l
    branches = _sorted_branches(task)
    V_grid, pairs_grid, pairs_start, pairs_end = _pair_counts(task, branches)
    rows, checks = [], []
    if not branches.empty:
        for bid, b, topo, mu, floq, judged in _branch_indicators(task, branches, pairs_start):
            end = b["hopf_end"].iat[0]
            if end:
                expected = end == "super" and other_unstable_pairs(pairs_end[bid], end) == 0
                checks.append(dict(l=l, branch_id=bid, end_criticality=end, consistent=bool(topo[-1] == expected)))
            for k, r in enumerate(b.itertuples()):
                verdict_sim = verdicts[(l, int(bid), int(r.point))] if k in judged else None
                f = None if not np.isfinite(mu[k]) else bool(floq[k])
                if f is not None and f == bool(topo[k]):
                    verdict, source = bool(topo[k]), "topology+floquet"
                    if verdict_sim is not None and verdict_sim != verdict:
                        verdict, source = verdict_sim, "simulation"
                elif verdict_sim is not None:
                    verdict, source = verdict_sim, "simulation"
                else:
                    verdict, source = bool(topo[k]), "topology"
                rows.append(
                    dict(
                        l=l,
                        branch_id=bid,
                        point=r.point,
                        stable_topology=bool(topo[k]),
                        stable_floquet=f,
                        stable_simulation=verdict_sim,
                        stable=verdict,
                        verdict_source=source,
                    )
                )
    labels = pd.DataFrame(rows, columns=COLUMNS)
    if len(labels):
        shapes = orbit_shapes(task.orbits)
        distinct = distinct_stable_cycles(branches, labels["stable"].to_numpy(dtype=bool), V_grid, shapes)
    else:
        distinct = [[] for _ in V_grid]
    cycles = np.array([len(c) for c in distinct], dtype=int)
    chart = pd.DataFrame(
        dict(V=V_grid, l=l, domain=domain_of(pairs_grid, cycles), stable_cycles=cycles, unstable_pairs=pairs_grid, note=""),
        columns=SECTION_CHART_COLUMNS,
    )
    return labels, chart, checks, _cycle_checks(task, chart, distinct)


@dataclass(frozen=True)
class CycleCheck:
    """A run of speeds of one section where the labels find two or more distinct stable cycles
    of an unstable rectilinear motion (`two_stable_cycles`): the grid rows first..last of the
    section's chart, the speed V [m/s] in its middle, and there each cycle's nearest branch
    point as (branch_id, point, T [s], ψ, Ω, the tyre's own states or None)."""

    params: ModelParameters
    l: float
    first: int
    last: int
    V: float
    cycles: tuple
    settings: LabelSettings

    @property
    def key(self):
        return (self.l, self.first)


def _cycle_checks(task: LabelTask, chart: pd.DataFrame, distinct: list) -> list[CycleCheck]:
    """One `CycleCheck` per run of `two_stable_cycles` rows of a section's chart."""
    rows = np.flatnonzero(chart["domain"].to_numpy() == "two_stable_cycles")
    if not rows.size:
        return []
    groups = task.orbits.groupby(["branch_id", "point"], sort=False)
    runs = np.split(rows, np.flatnonzero(np.diff(rows) > 1) + 1)
    out = []
    for run in runs:
        mid = int(run[run.size // 2])
        cycles = []
        for _, T, _, bid, point in distinct[mid]:
            o = groups.get_group((bid, point))
            cycles.append((bid, point, float(T), o["psi"].to_numpy(), o["Omega"].to_numpy(), orbit_states(task.params, o)))
        V = float(chart["V"].iat[mid])
        out.append(CycleCheck(task.params, task.l, int(run[0]), int(run[-1]), V, tuple(cycles), task.settings))
    return out


def simulated_attractors(c: CycleCheck) -> tuple[int, str]:
    """(number of distinct attractors, note) the simulator finds at c.V started on each of
    c.cycles: each run goes on for `settings.confirm_periods` of its cycle's periods, and two runs
    end on one attractor when their late amplitudes (`simulate.late_amplitude`, the last fifth)
    are closer than half their start amplitudes' difference, or than 1 %. A run that has not
    settled on a cycle (`simulate.classify`) confirms nothing: the note says so."""
    s = c.settings
    starts, ends = [], []
    for bid, point, T, psi, Om, states in c.cycles:
        state = sim.state_on_orbit(c.params, c.V, c.l, psi, Om, T, states=states)
        run = sim.simulate(c.params, c.V, c.l, s.confirm_periods * T, dt=T / (len(psi) * s.substeps), state=state)
        amp0 = float(np.max(np.abs(psi)))
        if sim.classify(run.t, run.psi, amp0) != "cycle":
            return 1, f"not confirmed by the simulator: the run from branch {bid} point {point} did not settle on a cycle"
        starts.append(amp0)
        ends.append(sim.late_amplitude(run.t, run.psi))
    found = []  # (start, end) of one run per attractor
    for a0, a in zip(starts, ends, strict=True):
        if not any(abs(a - e) <= max(0.5 * abs(a0 - s0), 0.01 * max(a, e)) for s0, e in found):
            found.append((a0, a))
    if len(found) == len(c.cycles):
        return len(found), ""
    late = ", ".join(f"{a:.4g}" for a in ends)
    n = len(found)
    said = f"the simulator from each ends on {n} attractor(s) (late ψ_max {late} rad)"
    return n, f"{len(c.cycles)} stable cycles merged into {n}: {said}"


def apply_cycle_checks(chart: pd.DataFrame, checks: list[CycleCheck], found: list) -> pd.DataFrame:
    """The sections' chart with every `CycleCheck`'s rows set to the simulator's count of
    attractors (`simulated_attractors`) and its note."""
    chart = chart.copy()
    for c, (n, note) in zip(checks, found, strict=True):
        rows = (chart["l"] == c.l).to_numpy().nonzero()[0][c.first : c.last + 1]
        chart.iloc[rows, chart.columns.get_loc("stable_cycles")] = n
        chart.iloc[rows, chart.columns.get_loc("note")] = note
        at = chart.iloc[rows]
        named = domain_of(at["unstable_pairs"].to_numpy(), at["stable_cycles"].to_numpy())
        chart.iloc[rows, chart.columns.get_loc("domain")] = named
    return chart


CHECK_COLUMNS = ["l", "branch_id", "end_criticality", "consistent"]


def compute_labels(p: ModelParameters, sections, branches, orbits, floquet, s: LabelSettings, v_window, executor=None):
    """(labels, section_chart, branch_checks) DataFrames. Pure: no files. sections: the
    continuation's caster lengths (a section without branches is still charted)."""
    executor = executor or Executor()

    def at(df, l):
        return df[np.isclose(df["l"], l, rtol=0, atol=1e-12)]

    tasks = [LabelTask(p, float(l), at(branches, l), at(orbits, l), at(floquet, l), s, tuple(v_window)) for l in sections]
    # the pair counts (exact crossings) once per section, for the judgements and the labels
    tasks = [replace(t, pairs=_pair_counts(t, _sorted_branches(t))) for t in tasks]
    # the simulated judgements of all sections as one pool (a section's cost is mostly its
    # judgements, which vary with l): the longest first, ~ the tips' life in steps, 1 / (V T)
    jobs = [j for t in tasks for j in section_judgements(t)]
    found = executor.map(_judge, jobs, "simulated judgements", cost=lambda j: 1.0 / (j.V * j.T))
    verdicts = {j.key: v for j, v in zip(jobs, found, strict=True)}
    parts = executor.map(functools.partial(label_section, verdicts=verdicts), tasks, "labels", cost=lambda t: len(t.branches))
    labels = pd.concat([part[0] for part in parts], ignore_index=True) if parts else pd.DataFrame(columns=COLUMNS)
    chart = pd.concat([part[1] for part in parts], ignore_index=True)
    # two stable cycles only where the simulator, started on each, stays on different attractors
    cycle_checks = [c for part in parts for c in part[3]]
    found = executor.map(simulated_attractors, cycle_checks, "two-cycle checks", cost=lambda c: 1.0 / c.V)
    chart = apply_cycle_checks(chart, cycle_checks, found)
    labels = labels.astype({"stable_topology": bool, "stable": bool})
    for col in ("stable_floquet", "stable_simulation"):
        labels[col] = labels[col].astype("boolean")
    checks = pd.DataFrame([c for part in parts for c in part[2]], columns=CHECK_COLUMNS)
    return labels, chart, checks


def domain_areas(chart: pd.DataFrame) -> dict:
    """Area [m/s · m] of each domain: its speed width per section, trapezoid over l."""
    ls = np.sort(chart["l"].unique())
    out = {}
    for d in DOMAINS:
        widths = []
        for l in ls:
            sec = chart[chart["l"] == l].sort_values("V")
            dv = np.diff(sec["V"]).mean() if len(sec) > 1 else 0.0
            widths.append(float((sec["domain"] == d).sum() * dv))
        out[d] = float(np.trapezoid(widths, ls)) if len(ls) > 1 else 0.0
    return out


def merged_cycles(chart: pd.DataFrame) -> list[tuple[float, float, float, str]]:
    """(l, V_low, V_high, note) of every run of a section's chart where two stable cycles were
    merged (`simulated_attractors`)."""
    if "note" not in chart:
        return []
    out = []
    for (l, note), g in chart[chart["note"].fillna("") != ""].groupby(["l", "note"], sort=False):
        out.append((float(l), float(g["V"].min()), float(g["V"].max()), str(note)))
    return out


def summary(labels: pd.DataFrame, checks: pd.DataFrame, branches: pd.DataFrame, chart: pd.DataFrame | None = None) -> dict:
    """What each indicator labelled, where topology and Floquet disagreed, and (chart: the
    sections' chart) where two stable cycles were merged."""
    f = labels["stable_floquet"]
    both = f.notna()
    dis = labels[both & (f != labels["stable_topology"])]
    where = dis.merge(branches[["l", "branch_id", "point", "V", "kind"]], on=["l", "branch_id", "point"])
    simulated = labels["stable_simulation"].notna()
    return dict(
        points=len(labels),
        topology=len(labels),
        floquet=int(both.sum()),
        simulated_decided=int(simulated.sum()),
        disagreements=len(dis),
        disagreements_at_folds=int((where["kind"] == BranchKind.FOLD).sum()),
        disagreement_places=[(float(r.l), float(r.V), r.kind) for r in where.itertuples()],
        simulation_vs_topology=int((labels["stable_simulation"][simulated] == labels["stable_topology"][simulated]).sum()),
        simulation_vs_verdict=int((labels["stable_simulation"][simulated] == labels["stable"][simulated]).sum()),
        verdict_sources=labels["verdict_source"].value_counts().to_dict(),
        branch_ends_checked=len(checks),
        branch_ends_consistent=int(checks["consistent"].sum()) if len(checks) else 0,
        merged_cycles=[] if chart is None else merged_cycles(chart),
    )
