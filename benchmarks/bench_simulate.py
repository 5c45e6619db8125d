"""Benchmark: simulated seconds per wall second of the non-smooth simulator at paper-damped,
V = 0.7 m/s, l = 0.15 m, default step (target: 10 s of motion in under 2 s), plus the
time-step convergence of the limit-cycle amplitude there.

Run with `make benchmark`; results go to benchmarks/results/simulate.json (and stdout).
"""

from __future__ import annotations

import time
from pathlib import Path

from results_io import write_result

from shimmy_cli.config import load_config
from shimmy_cli.model import simulate as sim

ROOT = Path(__file__).resolve().parents[1]


def main():
    p = load_config(ROOT / "configs" / "paper-damped.toml").model
    V, l, t_end = 0.7, 0.15, 10.0
    dt = sim.default_time_step(p, V, l)
    sim.simulate(p, V, l, 0.5, psi0=0.05)  # warm-up
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        run = sim.simulate(p, V, l, t_end, psi0=0.05)
        walls.append(time.perf_counter() - t0)
    amp = sim.late_amplitude(run.t, run.psi)
    fine = sim.simulate(p, V, l, t_end, dt=dt / 2, psi0=0.05)
    amp_fine = sim.late_amplitude(fine.t, fine.psi)
    row = dict(
        config="paper-damped",
        V=V,
        l=l,
        t_end_s=t_end,
        dt_s=dt,
        wall_s_best_of_3=round(min(walls), 3),
        simulated_s_per_wall_s=round(t_end / min(walls), 2),
        late_amplitude_rad=amp,
        late_amplitude_half_dt_rad=amp_fine,
        amplitude_change_on_halving_dt=abs(amp / amp_fine - 1),
    )
    write_result("simulate", row)


if __name__ == "__main__":
    main()
