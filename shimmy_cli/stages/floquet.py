"""Stage `floquet`: Floquet multipliers of every computed limit cycle.

Reads branches.parquet and orbits.parquet of the continuation stage (and its collocation mesh
from their metadata); for each branch point builds the variational equation on the orbit
(analytic contact derivative by delay) and the monodromy matrix from its extended Jacobian.
Writes floquet.parquet: l, branch_id, point, mu_max (largest non-trivial multiplier modulus),
trivial_error (distance of the closest multiplier to 1), stable (mu_max < 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .. import __version__, store
from ..config import Config
from ..errors import ShimmyInputError
from ..model.orbit import OrbitProblem
from ..model.parameters import ModelParameters
from ..numerics.collocation import PeriodicMesh
from ..numerics.continuation import Inadmissible
from ..numerics.floquet import monodromy, multipliers

COLUMNS = ["l", "branch_id", "point", "mu_max", "trivial_error", "stable"]
TRIVIAL_WARN = 1e-2  # a trivial multiplier further than this from 1 flags an inaccurate orbit


def orbit_multipliers(problem: OrbitProblem, u, towing_speed):
    """`Multipliers` of the orbit u = (Ω, ψ, T) at towing speed V."""
    T = u[-1]
    return multipliers(monodromy(problem.mesh, T, problem.variational_blocks(u, towing_speed)))


def _section(task):
    p, l, mesh, points = task
    problem = OrbitProblem(p, l, mesh)
    rows = []
    for bid, k, V, u in points:
        try:
            m = orbit_multipliers(problem, u, V)
            mu, err = m.mu_max, m.trivial_error
        except (Inadmissible, np.linalg.LinAlgError):
            mu, err = np.nan, np.nan
        rows.append(dict(l=l, branch_id=bid, point=k, mu_max=mu, trivial_error=err, stable=bool(mu < 1.0)))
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
        tasks.append((p, float(l), mesh, pts))
    return tasks


def compute_floquet(
    p, branches, orbits, intervals, degree, jobs=2, progress=True, backend="loky", scheduler=None, version=__version__
):
    """floquet DataFrame (COLUMNS) for every branch point. Pure: no files."""
    tasks = section_tasks(p, branches, orbits, PeriodicMesh(intervals, degree))
    tasks.sort(key=lambda t: -len(t[3]))  # longest first, for load balance
    parts = store.parallel_map(_section, tasks, jobs, "floquet", progress, backend=backend, scheduler=scheduler)
    table = pd.DataFrame([r for part in parts for r in part], columns=COLUMNS)
    return table.sort_values(["l", "branch_id", "point"], ignore_index=True)


@dataclass
class FloquetRun:
    table: pd.DataFrame
    inaccurate: pd.DataFrame  # points whose trivial multiplier is far from 1
    paths: list[Path]


def read_continuation(config: Config, out: Path):
    """(branches, orbits, continuation metadata), checked against the config."""
    files = [out / "branches.parquet", out / "orbits.parquet"]
    for f in files:
        if not f.is_file():
            raise ShimmyInputError(f"{f} is missing: run `shimmy continue --config {config.path}` first")
    branches, meta = store.read_table(files[0])
    orbits, _ = store.read_table(files[1])
    if meta.get("config_hash") != config.hash:
        raise ShimmyInputError(f"{files[0]} was made from another model (config hash differs): rerun continue")
    return branches, orbits, meta


def run_floquet(config: Config, out_dir, jobs=2, use_cache=True, progress=True, backend="loky", scheduler=None) -> FloquetRun:
    out = Path(out_dir)
    branches, orbits, meta_c = read_continuation(config, out)
    s = meta_c["settings"]
    cached = store.memory(use_cache).cache(compute_floquet, ignore=["jobs", "progress", "backend", "scheduler"])
    par = dict(jobs=jobs, progress=progress, backend=backend, scheduler=scheduler)
    table = cached(config.model, branches, orbits, s["intervals"], s["degree"], **par)
    settings = {"intervals": s["intervals"], "degree": s["degree"], "continuation_created": meta_c.get("created")}
    meta = store.run_metadata("floquet", config, settings)
    paths = [store.write_table(table, out / "floquet.parquet", meta)]
    inaccurate = table[~(table["trivial_error"] <= TRIVIAL_WARN)]
    return FloquetRun(table, inaccurate, paths)
