"""Stage `treadmill`: the paper's measurement protocol (sect. 6) run on the simulator.

For each caster length: raise the belt speed step by step, each speed held for a dwell time
and the wheel kicked by a small random yaw (the belt's roughness), until shimmy starts by
itself (onset speed; while an oscillation is still building up the speed is held for up to
MAX_HOLDS dwell times); then lower the speed step by step until the shimmy dies out (decay
speed; while it is still dying away the speed is held likewise). The state (yaw, yaw rate,
tyre deformation) is carried from step to step.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from .. import __version__, store
from ..config import Config, TreadmillSettings
from ..measurements import simulated_measurements
from ..model import simulate as sim
from ..model.parameters import ModelParameters

MAX_HOLDS = 6  # dwell times an operator waits at one speed while an oscillation builds up


def _hold(p, l, V, state, s: TreadmillSettings, rng, kick=True):
    """Hold speed V for the dwell time (after a random kick); (new state, late amplitude,
    trend: 'rest', 'cycle', 'growing' or 'decaying')."""
    dt = sim.default_time_step(p, V, l)
    if state is None:
        state = sim.initial_state(p, 0.0, 0.0, V * dt)
    if kick:
        state.psi += s.disturbance * rng.uniform(-1.0, 1.0)
    run = sim.simulate(p, V, l, s.dwell, dt=dt, state=state)
    return run.final, sim.late_amplitude(run.t, run.psi), sim.classify(run.t, run.psi, s.disturbance)


def treadmill_protocol(p: ModelParameters, caster_length: float, s: TreadmillSettings):
    """(summary row, per-step rows) for one caster length. Speeds are in m/s, amplitudes in rad."""
    rng = np.random.default_rng([s.seed, int(round(caster_length * 1e6))])
    speeds_up = np.arange(s.v_start, s.v_stop + 0.5 * s.v_step, s.v_step)
    steps, state = [], None
    onset = decay = np.nan
    for V in speeds_up:
        state, amp, trend = _hold(p, caster_length, V, state, s, rng)
        for _ in range(MAX_HOLDS - 1):  # an oscillation building up: wait and see
            if amp > s.threshold or trend != "growing":
                break
            state, amp, trend = _hold(p, caster_length, V, state, s, rng, kick=False)
        steps.append(dict(l=caster_length, sweep="up", V=V, amplitude=amp))
        if amp > s.threshold:
            onset = V
            break
    if np.isfinite(onset):
        for V in np.arange(onset - s.v_step, s.v_start - 0.5 * s.v_step, -s.v_step):
            state, amp, trend = _hold(p, caster_length, V, state, s, rng)
            for _ in range(MAX_HOLDS - 1):  # a shimmy dying away slowly (near the fold): wait and see
                if amp < s.threshold or trend != "decaying":
                    break
                state, amp, trend = _hold(p, caster_length, V, state, s, rng, kick=False)
            steps.append(dict(l=caster_length, sweep="down", V=V, amplitude=amp))
            if amp < s.threshold:
                decay = V
                break
    return dict(l=caster_length, V_onset=onset, V_decay=decay), steps


def _one(task):
    p, l, s, run = task
    summary, steps = treadmill_protocol(p, l, replace(s, seed=s.seed + run))
    return summary | {"run": run}, [row | {"run": run} for row in steps]


def compute_treadmill(p, caster_lengths, s: TreadmillSettings, jobs=2, progress=True, runs=1, version=__version__):
    """(summary, steps) DataFrames for several caster lengths, in parallel. Pure: no files.
    runs > 1 repeats the protocol with the seeds seed, seed + 1, ... (column run)."""
    tasks = [(p, float(l), s, r) for l in caster_lengths for r in range(runs)]
    results = store.parallel_map(_one, tasks, jobs, "treadmill", progress)
    summary = pd.DataFrame([r[0] for r in results], columns=["l", "V_onset", "V_decay", "run"])
    steps = pd.DataFrame([row for r in results for row in r[1]], columns=["l", "sweep", "V", "amplitude", "run"])
    return summary, steps


@dataclass
class TreadmillRun:
    summary: pd.DataFrame
    steps: pd.DataFrame
    paths: list[Path]


def run_treadmill(
    config: Config,
    caster_lengths,
    s: TreadmillSettings,
    out_dir,
    jobs=2,
    use_cache=True,
    progress=True,
    runs=1,
    export=None,
    noise=0.0,
):
    """Run the protocol; with export, also write the results as a measurement file (CSV) with
    Gaussian noise of std `noise` [m/s], marked in its header as simulated."""
    from ..plotting import treadmill_figure

    cached = store.memory(use_cache).cache(compute_treadmill, ignore=["jobs", "progress"])
    summary, steps = cached(config.model, tuple(caster_lengths), s, jobs=jobs, progress=progress, runs=runs)
    out = Path(out_dir)
    settings = s.as_dict() | {"caster_lengths": list(caster_lengths), "runs": runs}
    meta = store.run_metadata("treadmill", config, settings)
    paths = [
        store.write_table(summary, out / "treadmill.parquet", meta),
        store.write_table(steps, out / "treadmill_steps.parquet", meta),
    ]
    paths += store.save_figure(treadmill_figure(steps, summary, s), out / "treadmill", formats=("png",))
    if export is not None:
        paths.append(export_measurements(summary.dropna(), export, noise, config, settings))
    return TreadmillRun(summary, steps, paths)


def export_measurements(summary: pd.DataFrame, path, noise: float, config: Config, settings: dict) -> Path:
    """Write treadmill results as a measurement CSV (see `measurements`), noise added, with a
    header saying plainly that the data are simulated."""
    rows = simulated_measurements(summary, noise, seed=settings["seed"])
    header = (
        "# SIMULATED DATA, NOT MEASURED.\n"
        f"# Made by `shimmy treadmill` (the paper's protocol on the simulator) on config {config.name}\n"
        f"# (hash {config.hash}), Gaussian noise of std {noise:g} m/s added to both speeds.\n"
        f"# Protocol: {json.dumps(settings)}\n"
        "# Speeds in m/s, caster length in m.\n"
    )
    with store.atomic_path(path) as tmp:
        tmp.write_text(header + rows.to_csv(index=False, float_format="%.6g"))
    return Path(path)
