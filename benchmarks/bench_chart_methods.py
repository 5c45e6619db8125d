"""Benchmark: the chart's fast dominant-eigenvalue method against `--method dense` and against
an independent spectral reference (Chebyshev collocation of the DDE's infinitesimal generator,
N = 40, `spectral_reference.py`), side by side on one grid (100 × 60 over V ∈ [0.1, 3] m/s,
l ∈ [0, 0.3] m) and 2 processes, both paper configs.

The chart times are the whole stage computation (grid, boundary refinement and polish); the
reference only finds the rightmost root at the grid points. Stability flags are compared
where the reference is decided: |Re λ| above 0.05 1/s (the semi-discretisation's own error
in the growth rate is well below that on this grid).

Run with `make benchmark`; results go to benchmarks/results/chart_methods.json.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from results_io import write_result
from spectral_reference import column

from shimmy_cli.config import chart_settings, load_config
from shimmy_cli.executor import Executor
from shimmy_cli.stages.chart import compute_chart

ROOT = Path(__file__).resolve().parents[1]
GRID = dict(v_min=0.1, v_max=3.0, n_v=100, l_min=0.0, l_max=0.3, n_l=60)
DECIDED = 0.05  # 1/s


def main():
    ex = Executor(jobs=2, progress=False)
    rows = []
    for name in ("paper-damped", "paper-undamped"):
        cfg = load_config(ROOT / "configs" / f"{name}.toml")
        p = cfg.model
        V = np.linspace(GRID["v_min"], GRID["v_max"], GRID["n_v"])
        ls = np.linspace(GRID["l_min"], GRID["l_max"], GRID["n_l"])
        ex.map(column, [(p, V[0], ls[:2], 40)] * 2)  # warm the worker pool: the reference's code
        warm = dict(GRID, n_v=4, n_l=2)
        for method in ("fast", "dense"):  # and the chart's (imports, first calls), as for the reference
            compute_chart(p, chart_settings(cfg, **warm, method=method), ex)
        t0 = time.perf_counter()
        ref = np.array(ex.map(column, [(p, v, ls, 40) for v in V])).T  # (n_l, n_v)
        t_ref = time.perf_counter() - t0
        result = {}
        for method in ("fast", "dense"):
            s = chart_settings(cfg, **GRID, method=method)
            t0 = time.perf_counter()
            chart, boundaries = compute_chart(p, s, ex)
            result[method] = (time.perf_counter() - t0, chart, boundaries)
        decided = np.abs(ref.real) > DECIDED
        ref_stable = ref.real < 0
        row = dict(config=name, grid="100x60", processes=2, spectral_reference_N=40, wall_s_spectral_reference=round(t_ref, 2))
        for method, (wall, chart, boundaries) in result.items():
            stable = chart["stable"].to_numpy().reshape(GRID["n_l"], GRID["n_v"])
            row[f"wall_s_chart_{method}"] = round(wall, 2)
            row[f"flags_differ_from_reference_{method}"] = int((stable != ref_stable)[decided].sum())
            row[f"boundary_points_{method}"] = len(boundaries)
        fast, dense = result["fast"][1], result["dense"][1]
        row["decided_points"] = int(decided.sum())
        row["speedup_fast_vs_reference"] = round(t_ref / result["fast"][0], 1)
        row["speedup_fast_vs_dense"] = round(result["dense"][0] / result["fast"][0], 1)
        row["fast_vs_dense_flags_differ"] = int((fast["stable"] != dense["stable"]).sum())
        row["fast_vs_dense_max_rel_radius"] = float(np.max(np.abs(fast["spectral_radius"] / dense["spectral_radius"] - 1)))
        rows.append(row)
    write_result("chart_methods", dict(results=rows))


if __name__ == "__main__":
    main()
