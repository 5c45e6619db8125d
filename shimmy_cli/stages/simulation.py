"""Stage `simulate`: one time-domain run of the non-smooth model from a yaw kick.

Writes the time series (t, psi, Omega, sliding_fraction) with the late-time amplitude and the
outcome (rest, cycle, growing, decaying) in the metadata, a plot of ψ(t) and a snapshot of the
contact patch at the end.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .. import store
from ..cache import cached_compute
from ..config import Config, SimulationSettings
from ..model import simulate as sim
from ..model.linear import reference_frequency
from ..model.parameters import ModelParameters
from ..provenance import metadata


def compute_simulation(p: ModelParameters, s: SimulationSettings, progress: bool = False):
    """(time series DataFrame, summary dict, contact snapshot DataFrame). Pure: no files."""
    bar = None
    if progress:
        from rich.console import Console
        from rich.progress import Progress

        bar = Progress(console=Console(stderr=True), transient=True)
        task = bar.add_task(f"simulating {s.t_end:g} s", total=1.0)
        bar.start()
    try:
        on_step = (lambda f: bar.update(task, completed=f)) if bar else None
        run = sim.simulate(p, s.speed, s.caster_length, s.t_end, dt=s.dt, psi0=s.psi0, omega0=s.omega0, on_step=on_step)
    finally:
        if bar:
            bar.stop()
    kick = max(abs(s.psi0), abs(s.omega0) / reference_frequency(p, s.caster_length), 1e-12)
    dt = s.dt or sim.default_time_step(p, s.speed, s.caster_length)
    summary = dict(
        late_amplitude=sim.late_amplitude(run.t, run.psi),
        outcome=sim.classify(run.t, run.psi, kick),
        time_step=float(run.t[1] - run.t[0]) if len(run.t) > 1 else dt,
    )
    series = pd.DataFrame(dict(t=run.t, psi=run.psi, Omega=run.Omega, sliding_fraction=run.sliding_fraction))
    snap = run.snapshot
    patch = pd.DataFrame(dict(x=snap["x"], q=snap["q"], sliding=snap["sliding"]))
    patch = patch[patch["x"] >= -p.a].reset_index(drop=True)
    return series, summary, patch


@dataclass
class SimulationRun:
    series: pd.DataFrame
    summary: dict
    patch: pd.DataFrame
    paths: list[Path]


def default_output(config: Config, s: SimulationSettings) -> Path:
    return Path("data/results") / config.name / f"simulation_V{s.speed:g}_l{s.caster_length:g}_psi{s.psi0:g}.parquet"


def run_simulation(config: Config, s: SimulationSettings, out_file=None, use_cache=True, progress=True) -> SimulationRun:
    from ..plotting import simulation_figure

    meta = metadata("simulate", config, s.as_dict())
    (series, summary, patch), _ = cached_compute(
        "simulate", meta["input_hash"], lambda: compute_simulation(config.model, s, progress), use_cache
    )
    meta["summary"] = summary
    out_file = Path(out_file) if out_file else default_output(config, s)
    paths = [store.write_table(series, out_file, meta)]
    fig = simulation_figure(series, patch, config.model, s, summary)
    paths += store.save_figure(fig, out_file.parent / out_file.stem, formats=("png",))
    return SimulationRun(series, summary, patch, paths)
