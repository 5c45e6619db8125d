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

from .. import store
from ..cache import cached_compute
from ..config import Config, TreadmillSettings
from ..executor import Executor
from ..figure_formats import DEFAULT_FORMATS
from ..measurements import simulated_amplitudes, simulated_measurements
from ..model import simulate as sim
from ..model.parameters import ModelParameters
from ..provenance import metadata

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


def _sweep(p, l, speeds, state, s: TreadmillSettings, rng, sweep: str):
    """Hold each speed in turn until the shimmy starts (sweep 'up': late amplitude above the
    threshold) or dies out ('down': below it), waiting up to MAX_HOLDS dwell times while an
    oscillation is still growing (up) or dying away (down). (speed where it happened or nan,
    state, per-step rows)."""
    up = sweep == "up"
    waiting = "growing" if up else "decaying"

    def done(amp):
        return amp > s.threshold if up else amp < s.threshold

    steps = []
    for V in speeds:
        state, amp, trend = _hold(p, l, V, state, s, rng)
        for _ in range(MAX_HOLDS - 1):  # still building up / dying away: wait and see
            if done(amp) or trend != waiting:
                break
            state, amp, trend = _hold(p, l, V, state, s, rng, kick=False)
        steps.append(dict(l=l, sweep=sweep, V=V, amplitude=amp))
        if done(amp):
            return V, state, steps
    return np.nan, state, steps


def treadmill_protocol(p: ModelParameters, caster_length: float, s: TreadmillSettings):
    """(summary row, per-step rows) for one caster length. Speeds are in m/s, amplitudes in rad."""
    rng = np.random.default_rng([s.seed, int(round(caster_length * 1e6))])
    speeds_up = np.arange(s.v_start, s.v_stop + 0.5 * s.v_step, s.v_step)
    onset, state, steps = _sweep(p, caster_length, speeds_up, None, s, rng, "up")
    decay = np.nan
    if np.isfinite(onset):
        speeds_down = np.arange(onset - s.v_step, s.v_start - 0.5 * s.v_step, -s.v_step)
        decay, state, down = _sweep(p, caster_length, speeds_down, state, s, rng, "down")
        steps += down
    return dict(l=caster_length, V_onset=onset, V_decay=decay), steps


@dataclass(frozen=True)
class TreadmillTask:
    """One protocol run (seed offset `run`) at caster length l [m]."""

    params: ModelParameters
    l: float
    settings: TreadmillSettings
    run: int


def _one(task: TreadmillTask):
    summary, steps = treadmill_protocol(task.params, task.l, replace(task.settings, seed=task.settings.seed + task.run))
    return summary | {"run": task.run}, [row | {"run": task.run} for row in steps]


def compute_treadmill(p, caster_lengths, s: TreadmillSettings, executor: Executor | None = None, runs=1):
    """(summary, steps) DataFrames for several caster lengths, in parallel. Pure: no files.
    runs > 1 repeats the protocol with the seeds seed, seed + 1, ... (column run)."""
    executor = executor or Executor()
    tasks = [TreadmillTask(p, float(l), s, r) for l in caster_lengths for r in range(runs)]
    results = executor.map(_one, tasks, "treadmill")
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
    executor: Executor | None = None,
    use_cache=True,
    runs=1,
    export=None,
    noise=0.0,
    export_amplitudes=None,
    amplitude_noise=0.05,
    formats=DEFAULT_FORMATS,
):
    """Run the protocol; with export, also write the results as a measurement file (CSV) with
    Gaussian noise of std `noise` [m/s], marked in its header as simulated; with
    export_amplitudes, the shimmy amplitudes of the slowing-down sweeps as an amplitude file
    (relative noise amplitude_noise, which is also their psi_max_std)."""
    from ..plotting import treadmill_figure

    settings = s.as_dict() | {"caster_lengths": [float(v) for v in caster_lengths], "runs": runs}
    meta = metadata("treadmill", config, settings)
    (summary, steps), _ = cached_compute(
        "treadmill", meta["input_hash"], lambda: compute_treadmill(config.model, caster_lengths, s, executor, runs), use_cache
    )
    out = Path(out_dir)
    paths = [
        store.write_table(summary, out / "treadmill.parquet", meta),
        store.write_table(steps, out / "treadmill_steps.parquet", meta),
    ]
    paths += store.save_figure(treadmill_figure(steps, summary, s), out / "treadmill", formats)
    if export is not None:
        paths.append(export_measurements(summary.dropna(), export, noise, config, settings))
    if export_amplitudes is not None:
        rows = simulated_amplitudes(steps, amplitude_noise, s.threshold, seed=settings["seed"])
        paths.append(_export(rows, export_amplitudes, f"relative Gaussian noise of std {amplitude_noise:g}", config, settings))
    return TreadmillRun(summary, steps, paths)


def export_measurements(summary: pd.DataFrame, path, noise: float, config: Config, settings: dict) -> Path:
    """Write treadmill results as a measurement CSV (see `measurements`), noise added, with a
    header saying plainly that the data are simulated."""
    rows = simulated_measurements(summary, noise, seed=settings["seed"])
    return _export(rows, path, f"Gaussian noise of std {noise:g} m/s added to both speeds", config, settings)


def _export(rows: pd.DataFrame, path, noise_text: str, config: Config, settings: dict) -> Path:
    """Write simulated rows as CSV under a header saying plainly that they are simulated."""
    header = (
        "# SIMULATED DATA, NOT MEASURED.\n"
        f"# Made by `shimmy treadmill` (the paper's protocol on the simulator) on config {config.name}\n"
        f"# (hash {config.hash}), {noise_text}.\n"
        f"# Protocol: {json.dumps(settings)}\n"
        "# Speeds in m/s, caster length in m, amplitudes in rad.\n"
    )
    with store.atomic_path(path) as tmp:
        tmp.write_text(header + rows.to_csv(index=False, float_format="%.6g"))
    return Path(path)
