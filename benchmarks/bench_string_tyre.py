"""Benchmark: the stretched-string tyres' linear stages against the brush's on the same window
(paper-damped-string and paper-damped-tread against paper-damped: V 0.1-3 m/s, l 0-0.3 m).

The chart (100 x 60 grid, one process: for the glued string the semi-discretisation of the
extended state ψ, Ω, u with the rear tail's point delay, fast method, against the brush's ψ, Ω;
for the string with a tread, which has no state-space form, the exact chart of
`analysis/chart_exact.py`) and the Hopf curves (traced on the exact characteristic function; δ
left out). Medians of three interleaved runs. The continuation (one section, l = 0.15 m,
V 0.5-1.0 m/s, the configs' collocation mesh, one process) of the brush and of the string with
a tread, once each: seconds per branch point (the glued string has no periodic orbits).

Run with `make benchmark`; results go to benchmarks/results/string_tyre.json (and stdout).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np
from results_io import write_result

from shimmy_cli.config import ChartSettings, load_config
from shimmy_cli.executor import Executor
from shimmy_cli.model import hopf_curves as hc
from shimmy_cli.stages.chart import compute_chart

ROOT = Path(__file__).resolve().parents[1]
GRID = dict(v_min=0.1, v_max=3.0, n_v=100, l_min=0.0, l_max=0.3, n_l=60)


def _timed(func):
    t0 = time.perf_counter()
    out = func()
    return time.perf_counter() - t0, out


def _continuation_cost(name: str) -> dict:
    """Seconds per branch point of one section's continuation (the branches from its Hopf points)."""
    from shimmy_cli.analysis.branches import compute_continuation
    from shimmy_cli.config import continuation_settings, hopf_settings

    config = load_config(ROOT / "configs" / f"{name}.toml")
    s = continuation_settings(config, caster_lengths=(0.15,), v_min=0.5, v_max=1.0)
    warm = continuation_settings(config, caster_lengths=(0.15,), v_min=0.8, v_max=0.9)
    compute_continuation(config.model, None, warm, hopf_settings(config), Executor(jobs=1))  # kernels loaded
    t, (branches, _, folds) = _timed(lambda: compute_continuation(config.model, None, s, hopf_settings(config), Executor(jobs=1)))
    return dict(points=len(branches), folds=len(folds), seconds=round(t, 2), s_per_point=round(t / len(branches), 4))


def main():
    names = ("paper-damped", "paper-damped-string", "paper-damped-tread")
    models = {name: load_config(ROOT / "configs" / f"{name}.toml").model for name in names}
    window = hc.Window(GRID["v_min"], GRID["v_max"], GRID["l_min"], GRID["l_max"])
    executor = Executor(jobs=1)
    for p in models.values():  # compile and warm the kernels for both state dimensions
        compute_chart(p, ChartSettings(v_min=0.5, v_max=1.0, n_v=4, l_min=0.1, l_max=0.2, n_l=3), executor)
    times = {name: {"chart": [], "hopf_curves": []} for name in models}
    found = {}
    for _ in range(3):
        for name, p in models.items():
            t, (_, b) = _timed(lambda p=p: compute_chart(p, ChartSettings(**GRID), executor))
            times[name]["chart"].append(t)
            t, curves = _timed(lambda p=p: hc.trace_hopf_curves(p, window))
            times[name]["hopf_curves"].append(t)
            found[name] = dict(boundary_points=len(b), max_rel_error=float(np.abs(b["rel_error"]).max()), curves=len(curves))
    median = {name: {k: round(statistics.median(v), 3) for k, v in t.items()} for name, t in times.items()}
    continuation = {name: _continuation_cost(name) for name in ("paper-damped", "paper-damped-tread")}
    brush = median["paper-damped"]
    write_result(
        "string_tyre",
        dict(
            grid=GRID,
            wall_s=median,
            ratio={name: {k: round(median[name][k] / brush[k], 2) for k in brush} for name in names[1:]},
            target_ratio=2.0,
            found=found,
            continuation=continuation,
            continuation_ratio=round(
                continuation["paper-damped-tread"]["s_per_point"] / continuation["paper-damped"]["s_per_point"], 2
            ),
        ),
    )


if __name__ == "__main__":
    main()
