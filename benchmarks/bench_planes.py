"""Benchmark: `shimmy curves` in the (V, b_t) plane at l = 0.15 m against the same-size run in
the (V, l) plane, paper-damped.

Both on the same grids: the linear chart 200 x 150 (speeds x second-axis values), the curve
tracer's default scan levels, 5 continuation sections over the second axis' window; windows
V ∈ [0.1, 3] m/s for the chart and curves, [0.3, 1.6] m/s for the sections, l ∈ [0.1, 0.3] m
against b_t ∈ [0.1525, 1.22] N m s (a quarter to twice the paper's 0.61). Each through the CLI a
user would type, from an empty folder and an empty cache, 2 cores: `--no-folds` (chart, Hopf,
Hopf curves) and the whole command (with the sections, Floquet, labels, fold curves and the
domains). REPEATS runs of each, interleaved; medians compared. Target: the plane's run at most
1.5x the (V, l) run. Results: benchmarks/results/planes.json.
"""

from __future__ import annotations

import os
import shutil
import statistics
import sys
import tempfile
from pathlib import Path

from results_io import timed_shimmy, write_result

from shimmy_cli import store
from shimmy_cli.model.warmup import compile_kernels

ROOT = Path(__file__).resolve().parents[1]
REPEATS = 3
PLANES = {
    "l": ["--l-min", "0.1", "--l-max", "0.3"],
    "b_t": ["--parameter", "b_t", "--caster-length", "0.15"],
}


def _config(folder: Path) -> Path:
    text = (ROOT / "configs" / "paper-damped.toml").read_text()
    text = text.replace("l_min = 0.0", "l_min = 0.1")  # the (V, l) chart over the sections' span
    path = folder / "caster.toml"
    path.write_text(text + "\n[continuation]\nl_min = 0.1\nl_max = 0.3\nn_sections = 5\n")
    return path


def main(repeats: int = REPEATS):
    compile_kernels()
    runs = {(plane, folds): [] for plane in PLANES for folds in (False, True)}
    counts = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cfg = _config(tmp)
        for k in range(repeats):
            env = os.environ | {"SHIMMY_CACHE_DIR": str(tmp / f"cache{k}")}
            for (plane, folds), times in runs.items():
                out = tmp / f"{plane}-{folds}"
                shutil.rmtree(out, ignore_errors=True)
                args = ["curves", "--config", str(cfg), "--out", str(out), "--no-cache", *PLANES[plane]]
                times.append(timed_shimmy(args + ([] if folds else ["--no-folds"]), env))
                curves, _ = store.read_table(out / "hopf_curves.parquet")
                counts[(plane, folds)] = (int(curves["curve_id"].nunique()), len(curves))
                if folds:
                    fold, _ = store.read_table(out / "fold_curves.parquet")
                    counts[(plane, folds)] += (int(fold["curve_id"].nunique()),)
    med = {key: statistics.median(t) for key, t in runs.items()}
    rows = []
    for folds in (False, True):
        rows.append(
            dict(
                command="curves" if folds else "curves --no-folds",
                wall_s_l=round(med[("l", folds)], 2),
                wall_s_b_t=round(med[("b_t", folds)], 2),
                ratio=round(med[("b_t", folds)] / med[("l", folds)], 2),
                runs_s_l=[round(t, 2) for t in runs[("l", folds)]],
                runs_s_b_t=[round(t, 2) for t in runs[("b_t", folds)]],
                hopf_curves_and_points_l=list(counts[("l", folds)][:2]),
                hopf_curves_and_points_b_t=list(counts[("b_t", folds)][:2]),
                fold_curves_l=counts[("l", folds)][2] if folds else None,
                fold_curves_b_t=counts[("b_t", folds)][2] if folds else None,
            )
        )
    write_result("planes", dict(config="paper-damped", grid="200x150", cores=2, target_ratio=1.5, results=rows))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else REPEATS)
