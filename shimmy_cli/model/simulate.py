"""Time-domain simulation of the non-smooth caster model: the independent judge of stability.

J_A Ω' + b_t Ω = k ∫ (x - l) q dx, ψ' = Ω, with the contact of `contact.py`. Each step of
length dt integrates (ψ, Ω) by the classical Runge-Kutta scheme with the tips' anchors frozen
(the clamp applied to every stage's deformation), then advances the tips: sliding tips are
re-anchored on the limit and a new tip enters at x = a. Tips are spaced V dt apart.
Before t = 0 the wheel rolls straight (ψ ≡ 0, no deformation); at t = 0 it is kicked to
ψ(0) = psi0, Ω(0) = omega0 while the tips stick. Units: s, rad, rad/s, m/s.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from . import contact_kernels as kernels
from .contact import REAR_RAMP, TipState, periodic_contact
from .linear import reference_frequency
from .parameters import ModelParameters


def default_time_step(p: ModelParameters, towing_speed, caster_length, steps_per_period=64, min_steps_per_delay=40):
    """dt [s]: at least min_steps_per_delay steps per delay 2a/V and steps_per_period per
    natural period 2π/ω_ref."""
    delay = 2.0 * p.a / towing_speed
    period = 2.0 * np.pi / reference_frequency(p, caster_length)
    return float(min(delay / min_steps_per_delay, period / steps_per_period))


@dataclass
class CasterState:
    """Everything the simulator carries from one run (or treadmill speed step) to the next."""

    t: float
    psi: float
    Omega: float
    tips: TipState


@dataclass
class Simulation:
    t: np.ndarray
    psi: np.ndarray
    Omega: np.ndarray
    sliding_fraction: np.ndarray
    final: CasterState
    snapshot: dict = field(default_factory=dict)  # x, q, sliding of the tips at the end


def initial_state(p: ModelParameters, psi0: float, omega0: float, spacing: float) -> CasterState:
    return CasterState(t=0.0, psi=float(psi0), Omega=float(omega0), tips=TipState.straight_rolling(p, spacing))


def simulate(
    p: ModelParameters,
    towing_speed: float,
    caster_length: float,
    t_end: float,
    dt: float | None = None,
    state: CasterState | None = None,
    psi0: float = 0.0,
    omega0: float = 0.0,
    record_every: int = 1,
    on_step=None,
) -> Simulation:
    """Integrate for t_end seconds from `state` (default: straight rolling kicked to psi0, omega0).

    on_step(done_fraction) is called now and then (progress bars).
    """
    V, l = float(towing_speed), float(caster_length)
    dt = dt or default_time_step(p, V, l)
    n_steps = max(1, int(round(t_end / dt)))
    dt = t_end / n_steps
    st = state or initial_state(p, psi0, omega0, V * dt)
    J = p.inertia(l)
    x0, q0, psi0_, s = st.tips.x0, st.tips.q0, st.tips.psi0, st.tips.s
    psi, Om = float(st.psi), float(st.Omega)
    # the compiled loop runs in chunks (a multiple of record_every) so that progress can be told
    chunk = n_steps if on_step is None else max(record_every, (n_steps // 100) // record_every * record_every)
    pieces, done = [], 0
    while done < n_steps:
        m = min(chunk, n_steps - done)
        x0, q0, psi0_, s, psi, Om, psi_r, om_r, sl_r, x, q, sliding = kernels.rk4_run(
            p.a, p.sliding_coefficient, p.k, p.b_t, J, l, dt, V * dt, x0, q0, psi0_, s, psi, Om, m, record_every, REAR_RAMP
        )
        first = 0 if done == 0 else 1  # a chunk's row 0 is the previous chunk's last
        pieces.append((psi_r[first:], om_r[first:], sl_r[first:]))
        done += m
        if on_step is not None:
            on_step(done / n_steps)
    psi_rec, om_rec, sl_rec = (np.concatenate(col) for col in zip(*pieces, strict=True))
    t_rec = st.t + dt * record_every * np.arange(psi_rec.size)
    tips = TipState(x0=x0, q0=q0, psi0=psi0_, s=s)
    final = CasterState(t=st.t + n_steps * dt, psi=psi, Omega=Om, tips=tips)
    snapshot = dict(x=x, q=q, sliding=sliding)
    return Simulation(t_rec, psi_rec, om_rec, sl_rec, final, snapshot)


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


def state_on_orbit(p: ModelParameters, towing_speed, caster_length, psi, Omega, period) -> CasterState:
    """The simulator's state at t = 0 on a periodic orbit given on a uniform mesh (ψ, Ω at
    t_i = i T/N): the tips of the periodic contact at t_0 (the patch and the last tip behind
    it), each anchored where it is now."""
    f = periodic_contact(p, towing_speed, caster_length, psi, period)
    keep = f.x[:, 0] >= -p.a
    keep[max(int(np.argmax(keep)) - 1, 0)] = True
    x = f.x[keep, 0].copy()
    q = np.where(x < -p.a, f.q_trial[keep, 0], f.q[keep, 0])  # behind the patch: unclamped
    tips = TipState(x0=x, q0=q, psi0=np.full(x.size, float(psi[0])), s=np.zeros(x.size))
    return CasterState(t=0.0, psi=float(psi[0]), Omega=float(Omega[0]), tips=tips)


def period_peaks(t, psi, period, periods) -> np.ndarray:
    """max |ψ| over each period [kT, (k+1)T), k = 0..periods-1 [rad]."""
    k = np.minimum((t / period).astype(int), periods - 1)
    out = np.zeros(periods)
    np.maximum.at(out, k, np.abs(psi))
    return out


def perturbation_factor(
    p: ModelParameters,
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
):
    """Growth factor per period of a perturbation of a periodic orbit, measured by simulation.

    Two runs start on the orbit with Ω(0) raised by kick and by kick/2 (relative); the
    difference of their peak amplitudes per period cancels the small offset between the
    simulator's and the collocation's cycle and decays (or grows) like μ^k, μ the leading
    non-trivial multiplier. The time step is T / (N substeps), so that the initial tips sit on
    the simulator's grid. The runs go on `block` periods at a time, at most `periods`, and stop
    once the difference has fallen three decades (the fit is then decided), a run has left
    the orbit, or (decided_beyond given) the factor fitted from at least 8 periods is more
    than decided_beyond from 1. Returns the factor (inf if the perturbation left the orbit's
    neighbourhood, nan if it was lost in round-off).
    """
    V, l, T = float(towing_speed), float(caster_length), float(period)
    dt = T / (len(psi) * substeps)
    amp = float(np.max(np.abs(psi)))
    start = state_on_orbit(p, V, l, psi, Omega, T)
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
