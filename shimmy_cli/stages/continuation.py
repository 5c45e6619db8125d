"""Stage `continue`: families of shimmy limit cycles by collocation and pseudo-arclength
continuation in V, along sections of fixed caster length.

Reads hopf.parquet. Each section starts a branch at every Hopf point not yet reached by an
earlier branch, with a small cycle on the predicted cone, and follows it until it returns to a
Hopf point, leaves the speed window, or ends. Writes branches.parquet, orbits.parquet,
folds.parquet and figures (the ψ_max surface, one-parameter diagrams per section).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .. import __version__, store
from ..config import Config, ContinuationSettings, HopfSettings
from ..errors import ShimmyInputError
from ..model import hopf, linear
from ..model.orbit import OrbitProblem
from ..model.parameters import ModelParameters
from ..numerics import continuation as cont
from ..numerics.collocation import PeriodicMesh
from .hopf import criticality

KIND = {"start": "hopf", "regular": "regular", "fold": "fold", "stop": "hopf", "boundary": "end", "end": "end"}
BRANCH_COLUMNS = [
    "l",
    "branch_id",
    "point",
    "V",
    "T",
    "psi_max",
    "kind",
    "newton_iterations",
    "residual",
    "converged",
    "hopf_start",  # criticality (sub, super) of the Hopf point the branch started from
    "hopf_end",  # that of the Hopf point it returned to, or "" if it did not
]


def section_lengths(s: ContinuationSettings, caster_lengths=None) -> list[float]:
    if caster_lengths:
        return [float(v) for v in caster_lengths]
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
            out.append((V, w, cone, criticality(delta, hs.neutral_tol)))
    return out


def follow_branch(problem: OrbitProblem, V_cr, omega, cone_slope, s: ContinuationSettings):
    """The branch from one Hopf point (a cont.Branch), or None if its first cycle fails."""
    N, r0 = problem.N, s.start_amplitude
    V0 = V_cr + r0 / cone_slope
    u0, ok = problem.solve(V0, problem.guess(r0, omega), max_iter=15)
    if not ok:
        return None
    U0 = np.append(u0, V0)
    ahead = np.append(problem.guess(1.2 * r0, omega), V_cr + 1.2 * r0 / cone_slope)
    T0 = u0[-1]
    scale = np.concatenate([np.full(N, r0 * 2 * np.pi / T0), np.full(N, r0), [T0], [0.05]])
    opts = cont.ContinuationOptions(
        step=s.step,
        step_max=s.step_max,
        step_min=1e-3,
        max_points=s.max_points,
        lam_min=s.v_min,
        lam_max=s.v_max,
        scale=scale,
        newton_tol=1e-9,
    )

    def back_at_hopf(U):  # the branch starts at r0 and moves to larger amplitudes first
        return problem.amplitude(U[:-1]) < 0.5 * r0

    return cont.continue_branch(
        lambda U: problem.residual(U[:-1], U[-1]),
        U0,
        ahead - U0,
        jac=lambda U: problem.jacobian(U[:-1], U[-1]),
        options=opts,
        stop=back_at_hopf,
    )


def continue_section(task):
    """All branches at one caster length: (branch rows, orbit rows)."""
    p, l, points, s = task
    problem = OrbitProblem(p, l, PeriodicMesh(s.intervals, s.degree), jacobian_method=s.jacobian)
    branch_rows, orbit_rows = [], []
    covered = np.zeros(len(points), dtype=bool)
    theta = problem.mesh.points
    for h, (V_cr, omega, slope, crit) in enumerate(points):
        if covered[h]:
            continue
        covered[h] = True
        branch = follow_branch(problem, V_cr, omega, slope, s)
        if branch is None:
            continue
        bid = len({r["branch_id"] for r in branch_rows})
        end = ""
        if branch.points[-1].kind == "stop":  # returned to a Hopf point: do not start there again
            V_end = branch.points[-1].u[-1]
            nearest = min(range(len(points)), key=lambda i: abs(points[i][0] - V_end))
            end = points[nearest][3]
            others = [i for i in range(len(points)) if not covered[i]]
            if others:
                covered[min(others, key=lambda i: abs(points[i][0] - V_end))] = True
        for k, pt in enumerate(branch.points):
            Om, psi, T = problem.split(pt.u[:-1])
            branch_rows.append(
                dict(
                    l=l,
                    branch_id=bid,
                    point=k,
                    V=pt.u[-1],
                    T=T,
                    psi_max=float(np.max(np.abs(psi))),
                    kind=KIND[pt.kind],
                    newton_iterations=pt.newton_iterations,
                    residual=pt.residual,
                    converged=bool(np.isfinite(pt.residual) and pt.residual < 1e-6),
                    hopf_start=crit,
                    hopf_end=end,
                )
            )
            orbit_rows.append(pd.DataFrame(dict(l=l, branch_id=bid, point=k, t=theta * T, psi=psi, Omega=Om)))
    return branch_rows, orbit_rows


def link_folds(folds: pd.DataFrame, max_rel_dv=0.1) -> np.ndarray:
    """fold ids joining fold points of neighbouring sections, nearest in (V, ψ_max)."""
    ids = np.full(len(folds), -1)
    last: dict[int, int] = {}
    next_id = 0
    for l in np.sort(folds["l"].unique()):
        rows = np.flatnonzero(folds["l"].to_numpy() == l)
        pairs = sorted(
            (abs(folds["V"].iat[r] / folds["V"].iat[q] - 1) + abs(folds["psi_max"].iat[r] / folds["psi_max"].iat[q] - 1), r, c)
            for r in rows
            for c, q in last.items()
            if abs(folds["V"].iat[r] / folds["V"].iat[q] - 1) < max_rel_dv
        )
        new_last, used_r, used_c = {}, set(), set()
        for _, r, c in pairs:
            if r not in used_r and c not in used_c:
                ids[r], new_last[c] = c, r
                used_r.add(r)
                used_c.add(c)
        for r in rows:
            if r not in used_r:
                ids[r], new_last[next_id] = next_id, r
                next_id += 1
        last = new_last
    return ids


def compute_continuation(
    p,
    sections,
    hopf_table,
    s: ContinuationSettings,
    hs: HopfSettings,
    jobs=2,
    progress=True,
    backend="loky",
    scheduler=None,
    version=__version__,
):
    """(branches, orbits, folds) DataFrames for the sections. Pure: no files."""
    tasks = [(p, l, hopf_points_at(p, l, hopf_table, s, hs), s) for l in sections]
    parts = store.parallel_map(continue_section, tasks, jobs, "sections", progress, backend=backend, scheduler=scheduler)
    branches = pd.DataFrame([r for part in parts for r in part[0]], columns=BRANCH_COLUMNS)
    orbit_frames = [f for part in parts for f in part[1]]
    orbits = (
        pd.concat(orbit_frames, ignore_index=True)
        if orbit_frames
        else pd.DataFrame(columns=["l", "branch_id", "point", "t", "psi", "Omega"])
    )
    folds = branches[branches["kind"] == "fold"][["l", "V", "psi_max"]].reset_index(drop=True)
    folds["fold_id"] = link_folds(folds)
    return branches, orbits, folds


@dataclass
class ContinuationRun:
    branches: pd.DataFrame
    orbits: pd.DataFrame
    folds: pd.DataFrame
    paths: list[Path]
    sections: list[float]


def run_continuation(
    config: Config,
    s: ContinuationSettings,
    out_dir,
    caster_lengths=None,
    jobs=2,
    use_cache=True,
    progress=True,
    backend="loky",
    scheduler=None,
) -> ContinuationRun:
    from ..plotting import bifurcation_figure, surface_figure

    out = Path(out_dir)
    if not (out / "hopf.parquet").is_file():
        raise ShimmyInputError(f"{out / 'hopf.parquet'} is missing: run `shimmy hopf --config {config.path}` first")
    table, meta_h = store.read_table(out / "hopf.parquet")
    if meta_h.get("config_hash") != config.hash:
        raise ShimmyInputError(f"{out / 'hopf.parquet'} was made from another model (config hash differs): rerun hopf")
    hs = HopfSettings(**{k: v for k, v in meta_h["settings"].items() if k in HopfSettings.__dataclass_fields__})
    sections = section_lengths(s, caster_lengths)
    cached = store.memory(use_cache).cache(compute_continuation, ignore=["jobs", "progress", "backend", "scheduler"])
    branches, orbits, folds = cached(
        config.model, tuple(sections), table, s, hs, jobs=jobs, progress=progress, backend=backend, scheduler=scheduler
    )
    meta = store.run_metadata("continue", config, s.as_dict() | {"sections": sections, "hopf_settings": hs.as_dict()})
    paths = [
        store.write_table(branches, out / "branches.parquet", meta),
        store.write_table(orbits, out / "orbits.parquet", meta),
        store.write_table(folds, out / "folds.parquet", meta),
    ]
    paths += store.save_figure(surface_figure(branches, config.name), out / "surface")
    paths += store.save_figure(bifurcation_figure(branches, table, config.name), out / "sections")
    return ContinuationRun(branches, orbits, folds, paths, sections)
