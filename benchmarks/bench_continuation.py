"""Benchmark: limit-cycle continuation on paper-damped.

1. Time per continuation point at default resolution on one core, analytic Jacobian against
   the dense column-by-column finite-difference reference (--jacobian dense-fd), on the same
   stretch of the l = 0.15 m branch, and the largest difference of psi_max between the two.
2. Time per point of each of 30 sections (l in [0.1, 0.3] m) on one core, and the wall time of
   the 30 sections on 2 cores.
3. The whole `shimmy continue` command at l = 0.15 m on one core (chart and Hopf stages
   current in its folder): wall time per branch point, imports and figures included.

Run with `make benchmark`; results go to benchmarks/results/continuation.json (and stdout).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from results_io import write_result

from shimmy_cli.analysis import branches as cstage
from shimmy_cli.config import continuation_settings, hopf_settings, load_config
from shimmy_cli.executor import Executor

ROOT = Path(__file__).resolve().parents[1]


def per_point(p, s, points):
    t0 = time.perf_counter()
    rows, _ = cstage.continue_section(cstage.SectionTask(p, 0.15, tuple(points), s))
    wall = time.perf_counter() - t0
    return wall / len(rows), np.array([r["psi_max"] for r in rows]), len(rows)


def main():
    cfg = load_config(ROOT / "configs" / "paper-damped.toml")
    p, hs = cfg.model, hopf_settings(cfg)
    base = continuation_settings(cfg, max_points=20)
    points = cstage.hopf_points_at(p, 0.15, None, base, hs)[:1]
    analytic_s, psi_a, n = per_point(p, base, points)
    fd_s, psi_f, _ = per_point(p, continuation_settings(cfg, max_points=20, jacobian="dense-fd"), points)
    m = min(len(psi_a), len(psi_f))
    full = continuation_settings(cfg, n_sections=30, l_min=0.1, l_max=0.3)
    per_section = []
    for l in cstage.section_lengths(full):
        pts = cstage.hopf_points_at(p, l, None, full, hs)
        t0 = time.perf_counter()
        rows, _ = cstage.continue_section(cstage.SectionTask(p, l, tuple(pts), full))
        wall = time.perf_counter() - t0
        per_section.append(dict(l=round(l, 5), points=len(rows), s_per_point=round(wall / max(len(rows), 1), 4)))
    t0 = time.perf_counter()
    branches, _, folds = cstage.compute_continuation(p, None, full, hs, Executor(jobs=2, progress=False))
    wall30 = time.perf_counter() - t0
    command = whole_command()
    row = dict(
        config="paper-damped",
        mesh=f"{base.intervals} x {base.degree}",
        points_timed=n,
        s_per_point_analytic_1core=round(analytic_s, 4),
        s_per_point_dense_fd_1core=round(fd_s, 4),
        speedup=round(fd_s / analytic_s, 1),
        max_rel_psi_max_difference=float(np.max(np.abs(psi_a[:m] / psi_f[:m] - 1))),
        sections=30,
        wall_s_30_sections_2cores=round(wall30, 1),
        branch_points_30_sections=len(branches),
        folds_30_sections=len(folds),
        max_s_per_point_1core_30_sections=max(r["s_per_point"] for r in per_section),
        mean_s_per_point_1core_30_sections=round(
            sum(r["s_per_point"] * r["points"] for r in per_section) / sum(r["points"] for r in per_section), 4
        ),
        sections_1core=per_section,
        **command,
    )
    write_result("continuation", row)


def whole_command():
    """`shimmy continue` at l = 0.15 m, one job, in a folder whose chart and Hopf stages are current."""
    shimmy = Path(sys.executable).with_name("shimmy")
    with tempfile.TemporaryDirectory() as out:
        base = [str(shimmy), "continue", "--config", str(ROOT / "configs" / "paper-damped.toml"), "--out", out, "--quiet"]
        subprocess.run([str(shimmy), "hopf", *base[2:6], "--quiet"], check=True, capture_output=True)
        t0 = time.perf_counter()
        subprocess.run([*base, "--caster-length", "0.15", "--jobs", "1", "--no-cache"], check=True, capture_output=True)
        wall = time.perf_counter() - t0
        points = len(pd.read_parquet(Path(out) / "branches.parquet"))
    return dict(
        whole_command_l015_wall_s=round(wall, 2),
        whole_command_l015_points=points,
        whole_command_s_per_point=round(wall / points, 4),
    )


if __name__ == "__main__":
    main()
