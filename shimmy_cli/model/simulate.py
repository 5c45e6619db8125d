"""Time-domain simulation of a caster model: the independent judge of stability.

The model simulates itself (`model.interface.NonlinearCaster`: `simulate`, `rest_state`,
`state_on_orbit`, `default_time_step`; the brush tyre's in `brush_simulate`); what is judged
from the runs is here: late amplitudes, outcomes, and the growth factor per period of a
perturbation of a periodic orbit (`perturbation_factor`). Units: s, rad, rad/s, m/s.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Simulation:
    """A run: times t [s], ψ [rad], Ω [rad/s], the fraction of the contact that slides, the
    state at its end (to go on from: any object with t, psi, Omega) and a snapshot of the
    contact there (the brush: its tips' x, q, sliding)."""

    t: np.ndarray
    psi: np.ndarray
    Omega: np.ndarray
    sliding_fraction: np.ndarray
    final: object
    snapshot: dict = field(default_factory=dict)


def default_time_step(p, towing_speed, caster_length, **options) -> float:
    """The model's time step dt [s] at (V, l)."""
    return p.default_time_step(towing_speed, caster_length, **options)


def initial_state(p, psi0: float, omega0: float, spacing: float):
    """Straight rolling kicked to ψ(0) = psi0, Ω(0) = omega0 (spacing: V dt [m])."""
    return p.rest_state(psi0, omega0, spacing)


def simulate(p, towing_speed: float, caster_length: float, t_end: float, **options) -> Simulation:
    """Integrate the model for t_end seconds (options: dt, state, psi0, omega0, record_every,
    on_step; see the model's own `simulate`)."""
    return p.simulate(towing_speed, caster_length, t_end, **options)


def state_on_orbit(p, towing_speed, caster_length, psi, Omega, period, states=None):
    """The model's state at t = 0 on a periodic orbit given on a uniform mesh (states: the
    tyre's own, q (n, N), where it has any)."""
    return p.state_on_orbit(towing_speed, caster_length, psi, Omega, period, states=states)


def late_amplitude(t, psi, fraction=0.2):
    """Half peak-to-peak of ψ over the last `fraction` of the run [rad]."""
    tail = psi[t >= t[0] + (1.0 - fraction) * (t[-1] - t[0])]
    return 0.5 * float(tail.max() - tail.min())


def classify(t, psi, kick_scale, rest_ratio=0.01, cycle_tol=0.05):
    """'rest', 'cycle', 'growing' or 'decaying', from the amplitudes of the last two fifths."""
    last = late_amplitude(t, psi, 0.2)
    mask = (t >= t[0] + 0.6 * (t[-1] - t[0])) & (t < t[0] + 0.8 * (t[-1] - t[0]))
    prev = 0.5 * float(psi[mask].max() - psi[mask].min()) if mask.any() else last
    if last < rest_ratio * kick_scale and last <= prev:
        return "rest"
    if prev > 0 and abs(last / prev - 1.0) < cycle_tol:
        return "cycle"
    return "growing" if last > prev else "decaying"


def period_peaks(t, psi, period, periods) -> np.ndarray:
    """max |ψ| over each period [kT, (k+1)T), k = 0..periods-1 [rad]."""
    k = np.minimum((t / period).astype(int), periods - 1)
    out = np.zeros(periods)
    np.maximum.at(out, k, np.abs(psi))
    return out


def perturbation_factor(
    p,
    towing_speed,
    caster_length,
    psi,
    Omega,
    period,
    periods=25,
    substeps=2,
    kick=2e-3,
    block=4,
    decided_beyond=None,
    states=None,
):
    """Growth factor per period of a perturbation of a periodic orbit, measured by simulation.

    Two runs start on the orbit with Ω(0) raised by kick and by kick/2 (relative); the
    difference of their peak amplitudes per period cancels the small offset between the
    simulator's and the collocation's cycle and decays (or grows) like μ^k, μ the leading
    non-trivial multiplier. The time step is T / (N substeps), so that the initial tips sit on
    the simulator's grid. The runs go on `block` periods at a time, at most `periods`, and stop
    once the difference has fallen three decades (the fit is then decided), a run has left
    the orbit, or (decided_beyond given) the factor fitted from at least 8 periods is more
    than decided_beyond from 1. states: the tyre's own on the orbit's mesh, where it has
    any. Returns the factor (inf if the perturbation left the orbit's neighbourhood, nan if
    it was lost in round-off).
    """
    V, l, T = float(towing_speed), float(caster_length), float(period)
    dt = T / (len(psi) * substeps)
    amp = float(np.max(np.abs(psi)))
    start = state_on_orbit(p, V, l, psi, Omega, T, states=states)
    states = []
    for eps in (kick, kick / 2):
        st = copy.deepcopy(start)  # each run moves its tips on
        st.Omega *= 1.0 + eps
        states.append(st)
    tracks = [([], []), ([], [])]
    done = 0
    while done < periods:
        m = min(block, periods - done)
        for run_id, (ts, ps) in enumerate(tracks):
            run = simulate(p, V, l, m * T, dt=dt, state=states[run_id])
            states[run_id] = run.final
            ts.append(run.t[:-1])  # the last point opens the next period
            ps.append(run.psi[:-1])
        done += m
        peaks = [period_peaks(np.concatenate(ts), np.concatenate(ps), T, done) for ts, ps in tracks]
        if np.any(np.abs(peaks[0] - amp) > 0.25 * amp):
            return np.inf
        diff = np.abs(peaks[0] - peaks[1])
        floor = max(1e-3 * diff[0], 1e-9 * amp)
        if done > 2 and np.any(diff[2:] <= floor):
            break
        if decided_beyond is not None and done >= 8 and abs(_fitted_factor(diff, floor) - 1) > decided_beyond:
            break
    return _fitted_factor(diff, floor)


def _fitted_factor(diff, floor) -> float:
    """exp of the slope of ln diff over the periods k ≥ 2 (the first ones carry the faster
    multipliers) up to where diff first falls to `floor` (round-off); nan below 4 periods."""
    k = np.arange(diff.size)
    use = (k >= 2) & (diff > floor)
    use &= np.cumprod(use | (k < 2)).astype(bool)
    if use.sum() < 4:
        return np.nan
    return float(np.exp(np.polyfit(k[use], np.log(diff[use]), 1)[0]))
