"""Stage `floquet`: Floquet multipliers of every computed limit cycle.

Reads branches.parquet and orbits.parquet of the continuation stage (and its collocation mesh
from their metadata); for each branch point builds the variational equation on the orbit
(analytic contact derivative by delay) and the monodromy matrix from its extended Jacobian.
Writes floquet.parquet: l, branch_id, point, mu_max (largest non-trivial multiplier modulus),
trivial_error (distance of the closest multiplier to 1), stable (mu_max < 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..config import floquet_settings
from ..executor import Executor
from ..model.orbit import OrbitProblem
from ..model.parameters import ModelParameters
from ..numerics.collocation import PeriodicMesh
from ..numerics.floquet import monodromy, multipliers
from ..numerics.newton import Inadmissible
from .graph import Stage

COLUMNS = ["l", "branch_id", "point", "mu_max", "trivial_error", "stable"]
TRIVIAL_WARN = 1e-2  # a trivial multiplier further than this from 1 flags an inaccurate orbit


def orbit_multipliers(problem: OrbitProblem, u, towing_speed):
    """`Multipliers` of the orbit u = (Ω, ψ, T) at towing speed V."""
    T = u[-1]
    return multipliers(monodromy(problem.mesh, T, problem.variational_blocks(u, towing_speed)))


@dataclass(frozen=True)
class FloquetTask:
    """The branch points (branch_id, point, V, u) of one caster length l [m]."""

    params: ModelParameters
    l: float
    mesh: PeriodicMesh
    points: tuple


def _section(task: FloquetTask):
    problem = OrbitProblem(task.params, task.l, task.mesh)
    rows = []
    for bid, k, V, u in task.points:
        try:
            m = orbit_multipliers(problem, u, V)
            mu, err = m.mu_max, m.trivial_error
        except (Inadmissible, np.linalg.LinAlgError):
            mu, err = np.nan, np.nan
        rows.append(dict(l=task.l, branch_id=bid, point=k, mu_max=mu, trivial_error=err, stable=bool(mu < 1.0)))
    return rows


def section_tasks(p: ModelParameters, branches: pd.DataFrame, orbits: pd.DataFrame, mesh: PeriodicMesh):
    """One task per caster length: the branch points with their orbits as u vectors."""
    tasks = []
    orbit_groups = orbits.groupby(["l", "branch_id", "point"], sort=False)
    for l, sec in branches.groupby("l", sort=True):
        pts = []
        for r in sec.itertuples():
            o = orbit_groups.get_group((l, r.branch_id, r.point))
            pts.append((int(r.branch_id), int(r.point), float(r.V), np.concatenate([o["Omega"], o["psi"], [r.T]])))
        tasks.append(FloquetTask(p, float(l), mesh, tuple(pts)))
    return tasks


def compute_floquet(p, branches, orbits, intervals, degree, executor: Executor | None = None):
    """floquet DataFrame (COLUMNS) for every branch point. Pure: no files."""
    executor = executor or Executor()
    tasks = section_tasks(p, branches, orbits, PeriodicMesh(intervals, degree))
    tasks.sort(key=lambda t: -len(t.points))  # longest first, for load balance
    parts = executor.map(_section, tasks, "floquet")
    table = pd.DataFrame([r for part in parts for r in part], columns=COLUMNS)
    return table.sort_values(["l", "branch_id", "point"], ignore_index=True)


def inaccurate_points(table: pd.DataFrame) -> pd.DataFrame:
    """Points whose trivial multiplier is further than TRIVIAL_WARN from 1 (or unknown)."""
    return table[~(table["trivial_error"] <= TRIVIAL_WARN)]


def _compute(model, settings, inputs, executor):
    c = inputs["continue"]
    s = c.settings
    return {"floquet": compute_floquet(model, c["branches"], c["orbits"], s["intervals"], s["degree"], executor)}


STAGE = Stage(
    name="floquet",
    reads=("continue",),
    writes=("floquet",),
    settings=floquet_settings,
    compute=_compute,
    describe=lambda s, inputs: {k: inputs["continue"].settings[k] for k in ("intervals", "degree")},
)
