"""Brush-tyre contact with sticking and sliding: tip kinematics, the sliding clamp, the torque.

Conventions (shared PHYSICS.md): caster frame x forward along the wheel plane, joint at x = l,
contact patch x ∈ [-a, a], leading edge x = a. A tip anchored at caster coordinates (x0, q0)
when the yaw angle was ψ0, after the joint has travelled a distance s [m] since, sits at

    x - l = -s cos ψ + (x0 - l) cos Δ + q0 sin Δ,
    q     =  s sin ψ - (x0 - l) sin Δ + q0 cos Δ,      Δ = ψ - ψ0,

as long as it sticks (it keeps its ground position). If q leaves [s-(x), s+(x)],
s±(x) = ±N (a² - x²), it is clamped to the limit and re-anchored there (it slides). Tips enter at
x = a with q = 0 and leave at x = -a. Arrays of tips are ordered by age along their first axis,
oldest (rearmost) first. Lengths in m, angles in rad.

Two callers use the same kernels: the simulator (tips advanced step by step over a growing
history, `TipState`) and the collocation (a periodic yaw history, `periodic_contact`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .parameters import ModelParameters


def roll(caster_length, x0, q0, psi0, s, psi):
    """Sticking kinematics: caster coordinates (x, q) of tips with anchors (x0, q0, ψ0), travel s, yaw ψ."""
    d = psi - psi0
    cd, sd = np.cos(d), np.sin(d)
    rel = x0 - caster_length
    x = caster_length - s * np.cos(psi) + rel * cd + q0 * sd
    q = s * np.sin(psi) - rel * sd + q0 * cd
    return x, q


def sliding_limit(p: ModelParameters, x):
    """s+(x) = N (a² - x²) inside the patch, 0 outside [m]."""
    return p.sliding_coefficient * np.maximum(p.a**2 - x**2, 0.0)


def clamp(p: ModelParameters, x, q):
    """(q clamped to the sliding limits, mask of sliding tips)."""
    lim = sliding_limit(p, x)
    qc = np.clip(q, -lim, lim)
    return qc, qc != q


def patch_integrals(p: ModelParameters, caster_length, x, q):
    """(torque k ∫ (x - l) q dx [N m], lateral force k ∫ q dx [N]) by the trapezoid rule.

    x, q: tips ordered oldest first along axis 0 (x increasing), any trailing shape. The
    leading edge (a, 0) is added; the rear edge x = -a is cut by linear interpolation between
    the last tip inside and the first tip outside (tips further out contribute nothing).
    """
    a = p.a
    lead_shape = (1,) + x.shape[1:]
    x = np.concatenate([x, np.full(lead_shape, a)], axis=0)
    q = np.concatenate([q, np.zeros(lead_shape)], axis=0)
    x_l, x_r, q_l, q_r = x[:-1], x[1:], q[:-1], q[1:]
    # Cut each segment to [-a, a]: the left end moves to -a where it lies outside.
    width = x_r - x_l
    frac = np.where(width > 0, (-a - x_l) / np.where(width > 0, width, 1.0), 0.0)
    cut = (x_l < -a) & (x_r > -a)
    q_l = np.where(cut, q_l + frac * (q_r - q_l), q_l)
    x_l = np.where(cut, -a, x_l)
    inside = x_l >= -a
    dx = np.where(inside, x_r - x_l, 0.0)
    f_l, f_r = (x_l - caster_length) * q_l, (x_r - caster_length) * q_r
    torque = p.k * np.sum(0.5 * dx * (f_l + f_r), axis=0)
    force = p.k * np.sum(0.5 * dx * (q_l + q_r), axis=0)
    return torque, force


@dataclass
class TipState:
    """Tips in the patch for the simulator: anchors and travel since anchoring, oldest first."""

    x0: np.ndarray
    q0: np.ndarray
    psi0: np.ndarray
    s: np.ndarray

    @classmethod
    def straight_rolling(cls, p: ModelParameters, spacing: float) -> TipState:
        """Tips of straight rolling (ψ ≡ 0, q ≡ 0) every `spacing` metres, one beyond x = -a."""
        n = int(np.ceil(2 * p.a / spacing)) + 1
        x = p.a - spacing * np.arange(n)[::-1]
        zeros = np.zeros(n)
        return cls(x0=x, q0=zeros.copy(), psi0=zeros.copy(), s=zeros.copy())

    def deformation(self, p: ModelParameters, caster_length, psi, ds=0.0):
        """(x, q clamped, sliding mask) after a further travel ds at yaw ψ, without re-anchoring."""
        x, q = roll(caster_length, self.x0, self.q0, self.psi0, self.s + ds, psi)
        qc, sliding = clamp(p, x, q)
        return x, qc, sliding

    def advance(self, p: ModelParameters, caster_length, psi, ds) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Move on by ds at yaw ψ: re-anchor sliding tips, add a tip at the leading edge and
        drop tips that left (all but the youngest beyond x = -a). Returns the new (x, q, sliding)."""
        x, q, sliding = self.deformation(p, caster_length, psi, ds)
        s = np.where(sliding, 0.0, self.s + ds)
        x0 = np.where(sliding, x, self.x0)
        q0 = np.where(sliding, q, self.q0)
        psi0 = np.where(sliding, psi, self.psi0)
        out = np.flatnonzero(x < -p.a)
        first = out[-1] if out.size else 0  # keep the youngest tip that has left, for the rear edge
        keep = slice(first, None)
        self.x0 = np.append(x0[keep], p.a)
        self.q0 = np.append(q0[keep], 0.0)
        self.psi0 = np.append(psi0[keep], psi)
        self.s = np.append(s[keep], 0.0)
        return np.append(x[keep], p.a), np.append(q[keep], 0.0), np.append(sliding[keep], False)


def periodic_contact(p: ModelParameters, towing_speed, caster_length, psi, period):
    """Deformation over one period of a periodic yaw history on a uniform mesh.

    psi: ψ at t_i = i T / n, i = 0..n-1 (periodic, ψ_n = ψ_0). A tip enters at every mesh time
    and is followed step by step (rolling, then the clamp with re-anchoring) until it leaves;
    delays wrap around the period, also when 2a/V > T. Returns (x, q, sliding), arrays of shape
    (ages, n): column i holds the tips present at t_i, oldest first.
    """
    psi = np.asarray(psi, dtype=float)
    n = psi.size
    ds = towing_speed * period / n
    ages = int(np.ceil(2 * p.a / ds)) + 2  # enough steps for every tip to leave
    k = np.arange(n)  # entry index of each tip followed
    x0, q0, psi0, s = np.full(n, p.a), np.zeros(n), psi.copy(), np.zeros(n)
    xs, qs, sl = np.empty((ages, n)), np.empty((ages, n)), np.zeros((ages, n), dtype=bool)
    xs[0], qs[0] = p.a, 0.0
    for j in range(1, ages):
        psi_now = psi[(k + j) % n]
        x, q = roll(caster_length, x0, q0, psi0, s + ds, psi_now)
        qc, sliding = clamp(p, x, q)
        s = np.where(sliding, 0.0, s + ds)
        x0, q0, psi0 = np.where(sliding, x, x0), np.where(sliding, qc, q0), np.where(sliding, psi_now, psi0)
        xs[j], qs[j], sl[j] = x, qc, sliding
    # At mesh time i the tip of age j entered at i - j: gather, oldest (largest age) first.
    j = np.arange(ages)[::-1, None]
    entry = (np.arange(n)[None, :] - j) % n
    return xs[j, entry], qs[j, entry], sl[j, entry]
