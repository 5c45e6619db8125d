"""Benchmark: `shimmy fit` of three parameters (a, b_t, mu) to the example measurement set (12
onset/decay pairs from the treadmill protocol on paper-damped, 4 caster lengths x 3 runs, with
the slowing-down sweeps' amplitudes), the whole command as a user runs it (fresh folder,
--no-cache), on 2 worker processes (each evaluation's caster lengths side by side) and on one.
The number of model evaluations is the command's own count. Results:
benchmarks/results/fit.json.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results_io import write_result

ROOT = Path(__file__).resolve().parents[1]
SHIMMY = str(Path(sys.executable).with_name("shimmy"))
MEASUREMENTS = ROOT / "data" / "measurements"
FREE = ("a", "b_t", "mu")


def run(out: Path, jobs: int) -> dict:
    args = [SHIMMY, "fit", "--config", str(ROOT / "configs" / "paper-damped.toml"), "--out", str(out), "--no-cache"]
    args += ["--measurements", str(MEASUREMENTS / "example-simulated.csv")]
    args += ["--amplitudes", str(MEASUREMENTS / "example-simulated-amplitudes.csv"), "--jobs", str(jobs), "--quiet"]
    for name in FREE:
        args += ["--free", name]
    t0 = time.perf_counter()
    done = subprocess.run(args, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    evaluations = int(re.search(r"\((\d+) model evaluations\)", done.stdout).group(1))
    estimates = dict(re.findall(r"^  (\w+) = ([0-9.e+-]+) ±", done.stdout, flags=re.M))
    per_evaluation = round(wall / evaluations, 3)
    return dict(wall_s=round(wall, 1), evaluations=evaluations, s_per_evaluation=per_evaluation, estimates=estimates)


def main():
    with tempfile.TemporaryDirectory() as tmp:
        rows = {f"jobs_{jobs}": run(Path(tmp) / f"jobs{jobs}", jobs) for jobs in (2, 1)}
    rows["speedup"] = round(rows["jobs_1"]["wall_s"] / rows["jobs_2"]["wall_s"], 2)
    rows["same_estimates"] = rows["jobs_1"]["estimates"] == rows["jobs_2"]["estimates"]
    write_result("fit", dict(free=list(FREE), measurements=12, target_wall_s_2_cores=60, **rows))


if __name__ == "__main__":
    main()
