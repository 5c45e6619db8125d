"""Stage `floquet`: Floquet multipliers of every computed limit cycle.

Reads branches.parquet and orbits.parquet of the continuation stage (and its collocation mesh
from their metadata); for each branch point builds the variational equation on the orbit
(analytic contact derivative by delay) and the monodromy matrix from its extended Jacobian.
The contact's part of the variational equation is averaged over [floquet] phases sub-step
shifts of the orbit (`OrbitProblem.averaged_blocks`). Where the trivial multiplier is further
than [floquet] trivial_tol from 1, the average takes 4 times as many shifts (up to max_phases);
where it still is (and, with [floquet] refine = "stake", that error could change the stability
verdict), the orbit is solved again on finer meshes (up to max_intervals) and the multipliers
taken there. Writes
floquet.parquet: l, branch_id, point, mu_max (largest non-trivial multiplier modulus),
trivial_error (distance of the closest multiplier to 1), stable (mu_max < 1), intervals (the
mesh used), phases (the shifts averaged over), mu_max_error (μ_max's change between two
meshes, where the point was refined or [floquet] check_intervals asks for a second mesh; else
NaN), contact (how the orbit's patch slides over the period: sticking, sliding, resticking or
grazing, `contact.contact_kind`; the brush tyre's), n_unstable, mu_re / mu_im (the leading
multipliers), and cycle_bifurcations.parquet:
where a multiplier crosses the unit circle along a branch (fold, period_doubling, torus).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from ..config import FloquetSettings, floquet_settings
from ..executor import Executor
from ..model.orbit import OrbitProblem
from ..model.parameters import ModelParameters
from ..model.plane import resolve
from ..numerics.collocation import PeriodicMesh
from ..numerics.floquet import Multipliers, crossings, leading, multipliers
from ..numerics.newton import Inadmissible
from .base import Stage

COLUMNS = [
    "l",
    "branch_id",
    "point",
    "mu_max",
    "trivial_error",
    "stable",
    "intervals",  # collocation intervals of the orbit the multipliers come from
    "phases",  # sub-step shifts of the orbit the variational equation was averaged over
    "mu_max_error",  # |Δμ_max| between two meshes, where a second one was solved (else NaN)
    "contact",  # how the orbit's patch slides over the period (`contact.contact_kind`; "" for other tyres)
    "n_unstable",  # non-trivial multipliers outside the unit circle
    "mu_re",  # the leading non-trivial multipliers (up to 6, by decreasing modulus)
    "mu_im",
]
BIFURCATION_COLUMNS = ["l", "V", "psi_max", "kind", "multiplier_re", "multiplier_im", "branch_id", "point"]


def orbit_multipliers(problem: OrbitProblem, u, towing_speed, phases: int = 1):
    """`Multipliers` of the orbit u = (Ω, ψ, [q,] T) at towing speed V, the variational
    equation averaged over `phases` sub-step shifts (`OrbitProblem.averaged_blocks`)."""
    return multipliers(problem.monodromy(u, towing_speed, phases))


def refined_orbit(problem: OrbitProblem, u, towing_speed, intervals: int):
    """The orbit solved again at the same V on `intervals` intervals of the same degree, from
    the coarse one interpolated: (problem, u) or None if Newton fails."""
    fine = OrbitProblem(problem.params, problem.caster_length, PeriodicMesh(intervals, problem.mesh.degree))
    theta = fine.mesh.points
    coarse = problem.columns(u)
    guess = fine.vector({name: problem.mesh.evaluate(values, theta) for name, values in coarse.items()}, u[-1])
    u_fine, ok = fine.solve(towing_speed, guess)
    return (fine, u_fine) if ok else None


CHUNK = 16  # branch points per task: the points are independent, and a few sections balance over the cores
AT_STAKE = 5.0  # refine where |μ_max - 1| < AT_STAKE × trivial error: the verdict could flip
PHASE_STEP = 4  # where the trivial multiplier is off, the next average takes this many times the shifts


def at_stake(m) -> bool:
    """Whether the multipliers' error, as the trivial multiplier shows it, could change the
    stability verdict (or hide a crossing of the unit circle)."""
    return bool(abs(m.mu_max - 1.0) < AT_STAKE * m.trivial_error)


def averaged_multipliers(problem: OrbitProblem, u, towing_speed, tol: float, phases: int, max_phases: int | None = None):
    """(Multipliers, phases): averaged over `phases` sub-step shifts of the orbit, then, while
    the trivial multiplier is further than tol from 1, over PHASE_STEP times as many, up to
    max_phases (the same orbit: cheap against a finer mesh); the best trivial error wins. A
    model with its own monodromy (`OrbitProblem.own_monodromy`) is not averaged: phases 1."""
    if problem.own_monodromy:
        return orbit_multipliers(problem, u, towing_speed), 1
    m, used = orbit_multipliers(problem, u, towing_speed, phases), phases
    more = phases * PHASE_STEP
    while not m.trivial_error <= tol and more <= (max_phases or phases):
        finer = orbit_multipliers(problem, u, towing_speed, more)
        if finer.trivial_error < m.trivial_error:
            m, used = finer, more
        more *= PHASE_STEP
    return m, used


@dataclass
class Trusted:
    """What `trusted_multipliers` settled on: the multipliers, the mesh's intervals and the
    shifts they come from, and |Δμ_max| between the two meshes where a second one was solved
    (NaN otherwise)."""

    multipliers: Multipliers
    intervals: int
    phases: int
    mu_max_error: float = float("nan")


def trusted_multipliers(problem: OrbitProblem, u, towing_speed, settings: FloquetSettings) -> Trusted:
    """`averaged_multipliers` on the orbit's own mesh (settings.phases, up to max_phases),
    then, while the trivial multiplier is further than trivial_tol from 1 (refine "all") or
    that error could also change the verdict (`at_stake`, refine "stake"), on meshes of twice
    the intervals up to max_intervals. mu_max_error: μ_max's change from the orbit's mesh to
    the finest one solved, or to check_intervals (> 0: solved for every point that was not
    refined)."""
    s = settings
    tol, refine_all = s.trivial_tol, s.refine == "all"
    m, used_phases = averaged_multipliers(problem, u, towing_speed, tol, s.phases, s.max_phases)
    out = Trusted(m, problem.mesh.intervals, used_phases)
    first, base = m.mu_max, problem
    intervals = 2 * problem.mesh.intervals
    while not out.multipliers.trivial_error <= tol and (refine_all or at_stake(out.multipliers)) and intervals <= s.max_intervals:
        refined = refined_orbit(problem, u, towing_speed, intervals)
        if refined is None:
            break
        problem, u = refined
        finer, finer_phases = averaged_multipliers(problem, u, towing_speed, tol, s.phases, s.max_phases)
        out.mu_max_error = abs(finer.mu_max - first)
        if finer.trivial_error < out.multipliers.trivial_error:
            out.multipliers, out.intervals, out.phases = finer, intervals, finer_phases
        intervals *= 2
    if s.check_intervals and problem is base and s.check_intervals != base.mesh.intervals:
        checked = refined_orbit(base, u, towing_speed, s.check_intervals)
        if checked is not None:
            other, _ = averaged_multipliers(*checked, towing_speed, tol, s.phases, s.max_phases)
            out.mu_max_error = abs(other.mu_max - first)
    return out


@dataclass(frozen=True)
class FloquetTask:
    """The branch points (branch_id, point, V, u) of one caster length l [m], and the stage's
    settings."""

    params: ModelParameters
    l: float
    mesh: PeriodicMesh
    points: tuple
    settings: FloquetSettings = FloquetSettings()


def _section(task: FloquetTask):
    problem = OrbitProblem(task.params, task.l, task.mesh)
    here, caster_length = resolve(task.params, task.l)  # (in a parameter plane, task.l is the parameter's value)
    kind = getattr(here, "contact_kind", None)  # the brush tyre's (the tread has none yet)
    rows = []
    for bid, k, V, u in task.points:
        try:
            t = trusted_multipliers(problem, u, V, task.settings)
            m, used, phases, mu_error = t.multipliers, t.intervals, t.phases, t.mu_max_error
            mu, err, lead = m.mu_max, m.trivial_error, leading(m)
        except (Inadmissible, np.linalg.LinAlgError):
            mu, err, used, phases, lead = np.nan, np.nan, task.mesh.intervals, task.settings.phases, np.zeros(0, complex)
            mu_error = np.nan
        rows.append(
            dict(
                l=task.l,
                branch_id=bid,
                point=k,
                mu_max=mu,
                trivial_error=err,
                stable=bool(mu < 1.0),
                intervals=int(used),
                phases=int(phases),
                mu_max_error=float(mu_error),
                contact=kind(V, caster_length, problem.split(u)[1], u[-1]) if kind else "",
                n_unstable=int(np.sum(np.abs(lead) > 1)),
                mu_re=[float(v) for v in lead.real],
                mu_im=[float(v) for v in lead.imag],
            )
        )
    return rows


def section_tasks(p: ModelParameters, branches: pd.DataFrame, orbits: pd.DataFrame, mesh: PeriodicMesh):
    """One task per caster length: the branch points with their orbits as u vectors."""
    tasks = []
    orbit_groups = orbits.groupby(["l", "branch_id", "point"], sort=False)
    for l, sec in branches.groupby("l", sort=True):
        pts = []
        problem = OrbitProblem(p, float(l), mesh)
        for r in sec.itertuples():
            o = orbit_groups.get_group((l, r.branch_id, r.point))
            pts.append((int(r.branch_id), int(r.point), float(r.V), problem.vector(o, r.T)))
        tasks.append(FloquetTask(p, float(l), mesh, tuple(pts)))
    return tasks


def compute_floquet(p, branches, orbits, intervals, degree, executor: Executor | None = None, settings=None):
    """floquet DataFrame (COLUMNS) for every branch point. Pure: no files."""
    executor = executor or Executor()
    fs = settings or FloquetSettings()
    tasks = [
        replace(t, points=t.points[i : i + CHUNK], settings=fs)
        for t in section_tasks(p, branches, orbits, PeriodicMesh(intervals, degree))
        for i in range(0, len(t.points), CHUNK)
    ]
    parts = executor.map(_section, tasks, "floquet", cost=lambda t: len(t.points))  # longest first, for load balance
    table = pd.DataFrame([r for part in parts for r in part], columns=COLUMNS)
    return table.sort_values(["l", "branch_id", "point"], ignore_index=True)


def cycle_bifurcations(branches: pd.DataFrame, floquet: pd.DataFrame) -> pd.DataFrame:
    """The branches' own bifurcations (BIFURCATION_COLUMNS) where a multiplier crosses the unit
    circle between neighbouring points, located by linear interpolation along the branch; point
    is the branch point before the crossing. Points without multipliers are skipped."""
    rows = []
    merged = branches.merge(floquet, on=["l", "branch_id", "point"], how="inner")
    for (l, bid), b in merged.groupby(["l", "branch_id"], sort=True):
        b = b[np.isfinite(b["mu_max"])].sort_values("point")
        lead = [np.asarray(re) + 1j * np.asarray(im) for re, im in zip(b["mu_re"], b["mu_im"], strict=True)]
        V, psi, pts = b["V"].to_numpy(), b["psi_max"].to_numpy(), b["point"].to_numpy()
        for c in crossings(lead):
            k, s = c.point, c.fraction
            rows.append(
                dict(
                    l=l,
                    V=V[k] + s * (V[k + 1] - V[k]),
                    psi_max=psi[k] + s * (psi[k + 1] - psi[k]),
                    kind=c.kind,
                    multiplier_re=c.multiplier.real,
                    multiplier_im=c.multiplier.imag,
                    branch_id=int(bid),
                    point=int(pts[k]),
                )
            )
    return pd.DataFrame(rows, columns=BIFURCATION_COLUMNS)


def inaccurate_points(table: pd.DataFrame, tol: float) -> pd.DataFrame:
    """Points whose trivial multiplier is still further than tol from 1 (or unknown)."""
    return table[~(table["trivial_error"] <= tol)]


def _compute(model, settings, inputs, executor):
    c = inputs["continue"]
    s = c.settings
    table = compute_floquet(model, c["branches"], c["orbits"], s["intervals"], s["degree"], executor, settings)
    return {"floquet": table, "cycle_bifurcations": cycle_bifurcations(c["branches"], table)}


STAGE = Stage(
    name="floquet",
    reads=("continue",),
    writes=("floquet", "cycle_bifurcations"),
    settings=floquet_settings,
    compute=_compute,
    describe=lambda s, inputs: {k: inputs["continue"].settings[k] for k in ("intervals", "degree")},
    sliding=True,
)
