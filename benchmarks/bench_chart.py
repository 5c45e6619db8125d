"""Benchmark: the linear stability chart on the issue's grid (200 × 150 over V ∈ [0.1, 3] m/s,
l ∈ [0, 0.3] m) on 2 cores, with the boundary error against the exact D(iω) = 0.

Run with `make benchmark`; results go to benchmarks/results/chart.json (and stdout).
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

import numpy as np
from results_io import write_result

from shimmy_cli import __version__
from shimmy_cli.config import chart_settings, load_config
from shimmy_cli.executor import Executor
from shimmy_cli.model import linear
from shimmy_cli.stages.chart import compute_chart

ROOT = Path(__file__).resolve().parents[1]


def independent_error(p, boundaries):
    """Largest |V/V* - 1| against the phase-scan roots of D (not the stage's own polish)."""
    worst = 0.0
    for l, section in boundaries.groupby("l"):
        exact = np.array([v for v, _ in linear.exact_boundaries(p, l, 0.05, 4.0)])
        for V in section["V"]:
            worst = max(worst, float(np.min(np.abs(V / exact - 1.0))))
    return worst


def main():
    rows = []
    for name in ("paper-undamped", "paper-damped"):
        cfg = load_config(ROOT / "configs" / f"{name}.toml")
        settings = chart_settings(cfg, v_min=0.1, v_max=3.0, n_v=200, l_min=0.0, l_max=0.3, n_l=150)
        compute_chart(cfg.model, settings, Executor(jobs=2, progress=False))  # warm the worker pool
        t0 = time.perf_counter()
        chart, b = compute_chart(cfg.model, settings, Executor(jobs=2, progress=False))
        wall = time.perf_counter() - t0
        rows.append(
            dict(
                config=name,
                grid="200x150",
                jobs=2,
                wall_s=round(wall, 2),
                boundary_points=len(b),
                max_rel_error_polish=float(b["rel_error"].abs().max()),
                max_rel_error_phase_scan=independent_error(cfg.model, b),
            )
        )
        print(json.dumps(rows[-1]))
    write_result("chart", dict(version=__version__, machine=platform.machine(), cpus=2, results=rows))


if __name__ == "__main__":
    main()
