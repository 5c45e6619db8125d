"""Benchmark: the low-speed lobes of paper-undamped (l = 0.065 and 0.08 m, V = 0.12-1.2 m/s).

The cost of passing the corners and of refining the multipliers, one core each, serial:
- "plain": the corrector of 0.3 (no sphere corrector, no limits on the correction's distance
  or the tangent's turn) and multipliers on the continuation's mesh only;
- "now": the defaults (corners passed, corrections within half a step and 30°, multipliers
  refined to 80 intervals where their error could change the verdict).
Both on the same (continuous) contact model. Reports wall times, branch points, how the
branches end and the kinks found. Run with `python benchmarks/bench_lobes.py`; results go to
benchmarks/results/lobes.json.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

from results_io import write_result

from shimmy_cli.analysis import branches as cstage
from shimmy_cli.config import continuation_settings, floquet_settings, hopf_settings, load_config
from shimmy_cli.executor import SERIAL
from shimmy_cli.numerics import continuation as cont
from shimmy_cli.stages import floquet as fstage

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class PlainOptions(cont.ContinuationOptions):
    corners: bool = False
    max_turn: float = math.pi
    max_correction: float = 1.0


def run(cfg, plain: bool):
    s = continuation_settings(cfg, caster_lengths=(0.065, 0.08), v_min=0.12, v_max=1.2)
    fs = floquet_settings(cfg, max_intervals=s.intervals if plain else None)
    options = cstage.cont.ContinuationOptions
    cstage.cont.ContinuationOptions = PlainOptions if plain else options
    try:
        t0 = time.perf_counter()
        branches, orbits, _ = cstage.compute_continuation(cfg.model, None, s, hopf_settings(cfg), SERIAL)
        t1 = time.perf_counter()
        table = fstage.compute_floquet(cfg.model, branches, orbits, s.intervals, s.degree, SERIAL, fs)
        t2 = time.perf_counter()
    finally:
        cstage.cont.ContinuationOptions = options
    ends = branches.groupby(["l", "branch_id"])["kind"].last().value_counts().to_dict()
    return {
        "continuation_s": round(t1 - t0, 1),
        "floquet_s": round(t2 - t1, 1),
        "points": len(branches),
        "branches": int(branches.groupby(["l", "branch_id"]).ngroups),
        "branch_ends": ends,
        "kinks": int((branches["kind"] == "kink").sum()),
        "refined_points": int((table["intervals"] > s.intervals).sum()),
        "trivial_error_above_1e-3": int((table["trivial_error"] > 1e-3).sum()),
    }


def main():
    cfg = load_config(ROOT / "configs" / "paper-undamped.toml")
    write_result("lobes", dict(machine="2 cores, serial runs", plain=run(cfg, True), now=run(cfg, False)))


if __name__ == "__main__":
    main()
