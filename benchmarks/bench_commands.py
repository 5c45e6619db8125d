"""Benchmark: whole commands as a user runs them (subprocesses, start to exit, fresh output
folder, --no-cache, 2 cores), against a reference measured in the same run.

- import floor: a bare Python importing numpy, pandas, pyarrow, matplotlib.pyplot and numba;
  against it a tiny chart (4 x 2 on paper-damped). Target ≤ 1.5x.
- chart 100 x 60 (V 0.1-3 m/s, l 0-0.3 m) against an independent spectral method (Chebyshev
  collocation of the generator, N = 40, `spectral_reference.py`) run as its own program on a
  2-process pool. Target ≤ 0.2x.
- `shimmy continue` at l = 0.15 m on one core, chart and Hopf current in its folder: seconds a
  branch point. Target ≤ 0.05 s.
- a cold numba cache (NUMBA_CACHE_DIR empty, as after a plain `pip install .`): a 10 x 5 chart
  against a warm run plus one compilation of the kernels it uses (measured in a fresh process
  with an empty cache). Target ≤ 2x.

The timed pairs are interleaved REPEATS times and medians compared (every run is recorded).
Results: benchmarks/results/commands.json.
"""

from __future__ import annotations

import itertools
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
from results_io import write_result

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
SHIMMY = str(Path(sys.executable).with_name("shimmy"))
CONFIG = str(ROOT / "configs" / "paper-damped.toml")
REPEATS = 5
FLOOR = "import numpy, pandas, pyarrow, matplotlib.pyplot, numba"
GRID = ["--v-min", "0.1", "--v-max", "3.0", "--n-v", "100", "--l-min", "0.0", "--l-max", "0.3", "--n-l", "60"]
REFERENCE = f"""
import sys
sys.path.insert(0, {str(HERE)!r})
import numpy as np
from joblib import Parallel, delayed
from shimmy_cli.config import load_config
from spectral_reference import column
p = load_config({CONFIG!r}).model
V, ls = np.linspace(0.1, 3.0, 100), np.linspace(0.0, 0.3, 60)
roots = Parallel(n_jobs=2)(delayed(column)((p, v, ls, 40)) for v in V)
np.save(sys.argv[1], np.array(roots).T)
"""
CHART_KERNELS = """
from shimmy_cli.model import linear
from shimmy_cli.model.warmup import TABLE_1
linear.spectral_data(TABLE_1, 0.7, [0.1, 0.15], [20, 20], method="fast")
linear.semi_discretised_boundary(TABLE_1, 0.5, 20.0, 0.15, 20)
"""


def _timed(args, env=None) -> float:
    t0 = time.perf_counter()
    subprocess.run(args, check=True, capture_output=True, env=env)
    return time.perf_counter() - t0


RUN = itertools.count()


def _fresh(folder: Path) -> Path:
    """A new output folder beside `folder` for each run: a folder's current files are read, not computed."""
    return folder.with_name(f"{folder.name}-{next(RUN)}")


def _chart(folder: Path, *extra, env=None) -> float:
    out = str(_fresh(folder))
    return _timed([SHIMMY, "chart", "--config", CONFIG, "--out", out, "--no-cache", "--quiet", *extra], env)


def _pairs(first, second, repeats=REPEATS):
    """Interleaved runs: (times of first, times of second)."""
    a, b = [], []
    for _ in range(repeats):
        a.append(first())
        b.append(second())
    return a, b


def _summary(times) -> dict:
    return dict(median_s=round(statistics.median(times), 3), runs_s=[round(t, 3) for t in times])


def tiny_chart(tmp: Path) -> dict:
    floor, chart = _pairs(lambda: _timed([sys.executable, "-c", FLOOR]), lambda: _chart(tmp / "tiny", "--n-v", "4", "--n-l", "2"))
    ratio = statistics.median(chart) / statistics.median(floor)
    return dict(import_floor=_summary(floor), tiny_chart=_summary(chart), ratio=round(ratio, 2), target=1.5)


def big_chart(tmp: Path) -> dict:
    ref, chart = _pairs(
        lambda: _timed([sys.executable, "-c", REFERENCE, str(tmp / "roots.npy")]),
        lambda: _chart(tmp / "big", *GRID),
        repeats=3,
    )
    ratio = statistics.median(chart) / statistics.median(ref)
    return dict(spectral_reference=_summary(ref), chart_100x60=_summary(chart), ratio=round(ratio, 3), target=0.2)


def whole_continue(tmp: Path) -> dict:
    """Each run in a copy of a folder whose chart and Hopf stages are current."""
    upstream = tmp / "continue"
    subprocess.run([SHIMMY, "hopf", "--config", CONFIG, "--out", str(upstream), "--quiet"], check=True, capture_output=True)
    times = []
    for _ in range(REPEATS):
        out = shutil.copytree(upstream, _fresh(upstream))
        args = [SHIMMY, "continue", "--config", CONFIG, "--out", str(out), "--caster-length", "0.15", "--jobs", "1"]
        times.append(_timed([*args, "--quiet", "--no-cache"]))
    points = len(pd.read_parquet(out / "branches.parquet"))
    per_point = statistics.median(times) / points
    return dict(runs=_summary(times), points=points, s_per_point=round(per_point, 4), target_s_per_point=0.05)


def cold_cache(tmp: Path) -> dict:
    """A 10 x 5 chart with an empty numba cache against a warm one plus one compilation."""
    cold_dir, compile_dir = tmp / "numba-cold", tmp / "numba-compile"
    cold_dir.mkdir()
    compile_dir.mkdir()
    grid = ("--n-v", "10", "--n-l", "5")
    cold = _chart(tmp / "cold", *grid, env=os.environ | {"NUMBA_CACHE_DIR": str(cold_dir)})
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", CHART_KERNELS], check=True, env=os.environ | {"NUMBA_CACHE_DIR": str(compile_dir)})
    compilation = time.perf_counter() - t0
    warm = statistics.median(_chart(tmp / "warm", *grid) for _ in range(3))
    ratio = cold / (warm + compilation)
    return dict(
        cold_s=round(cold, 2), warm_s=round(warm, 2), one_compilation_s=round(compilation, 2), ratio=round(ratio, 2), target=2.0
    )


def main():
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        _chart(tmp / "warmup", "--n-v", "4", "--n-l", "2")  # the OS's file cache, as for any second command
        row = dict(
            tiny=tiny_chart(tmp),
            big=big_chart(tmp),
            continue_l015=whole_continue(tmp),
            cold_cache=cold_cache(tmp),
            cores=os.cpu_count(),
        )
    write_result("commands", row)


if __name__ == "__main__":
    main()
