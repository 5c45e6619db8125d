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

import math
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
    qc = np.minimum(np.maximum(q, -lim), lim)
    return qc, qc != q


class _Scalar:
    """The few numpy functions `_rear_edge` uses, for plain floats (the simulator's hot path)."""

    sign = staticmethod(lambda v: math.copysign(1.0, v) if v else 0.0)
    minimum = staticmethod(min)
    maximum = staticmethod(max)
    sqrt = staticmethod(math.sqrt)


def _rear_edge(p: ModelParameters, caster_length, x_prev, sigma_run, x1, q1, x2, q2, xp=np):
    """Exact ∫ (x - l) q dx and ∫ q dx over the rear sliding zone, [-a, x1].

    The sliding limit vanishes at the rear edge, so a sliding zone always runs from x = -a to
    a front where the sticking deformation meets the limit; at small amplitude it is far
    narrower than the tip spacing, and the trapezoid rule would make an error of first order
    in the spacing there. Tip 1 is the rearmost sticking tip, x_prev the tip behind it (or -a):
    on [-a, x_prev] the tips slide, q = σ_run N (a² - x²); on [x_prev, x1] the sticking
    deformation g is the line through tips 2 and 1 and q = σ min(σ g, N (a² - x²)), σ the sign
    of g at x_prev. Works on arrays (xp = numpy) and on floats (xp = _Scalar).
    """
    a, N, l = p.a, p.sliding_coefficient, caster_length
    slope = (q1 - q2) / xp.minimum(x1 - x2, -1e-12)
    g_prev = q1 + slope * (x_prev - x1)
    sigma = xp.sign(g_prev) + (g_prev == 0) * xp.sign(q1)
    m, c = sigma * slope, sigma * (q1 - slope * x1)  # σ g(x) = m x + c
    # L - σg = -N x² - m x + C is positive between its roots: there σ g < L, the tips stick
    C = N * a**2 - c
    half = xp.sqrt(xp.maximum(m * m + 4 * N * C, 0.0)) / (2 * N)
    centre = -m / (2 * N)
    lo = xp.minimum(xp.maximum(centre - half, x_prev), x1)
    hi = xp.minimum(xp.maximum(centre + half, x_prev), x1)

    def limit_part(x):  # antiderivatives of (x - l) L and of L, L = N (a² - x²)
        return x * x * (N * (a * a / 2 + l * x / 3) - N * x * x / 4) - N * l * a * a * x, N * x * (a * a - x * x / 3)

    def gap_part(x):  # antiderivatives of (x - l)(L - σg) and of (L - σg)
        moment = x * (-l * C + x * ((C + l * m) / 2 + x * ((l * N - m) / 3 - N * x / 4)))
        return moment, x * (C + x * (-m / 2 - N * x / 3))

    (m1, f1), (mp, fp), (m0, f0) = limit_part(x1), limit_part(x_prev), limit_part(-a)
    (mh, fh), (ml, fl) = gap_part(hi), gap_part(lo)
    moment = sigma_run * (mp - m0) + sigma * (m1 - mp - (mh - ml))
    force = sigma_run * (fp - f0) + sigma * (f1 - fp - (fh - fl))
    return moment, force


def _rear_edge_no_sliding(p: ModelParameters, caster_length, x_prev, sigma_run, x1, q1, x2, q2, xp=np):
    """Exact ∫_{-a}^{x1} (x - l) g dx and ∫ g dx, g the line through tips 2 and 1 (no clamp;
    x_prev and sigma_run are unused: without sliding tip 1 is the rearmost inside)."""
    a, l = p.a, caster_length
    slope = (q1 - q2) / xp.minimum(x1 - x2, -1e-12)
    g_edge = q1 + slope * (-a - x1)
    w = x1 + a
    force = w * (g_edge + q1) / 2
    mid = -a + w / 2  # (x - l) g is quadratic: Simpson's rule is exact
    moment = w / 6 * ((-a - l) * g_edge + 4 * (mid - l) * (g_edge + q1) / 2 + (x1 - l) * q1)
    return moment, force


def patch_integrals(p: ModelParameters, caster_length, x, q_trial, sliding=True):
    """(torque k ∫ (x - l) q dx [N m], lateral force k ∫ q dx [N]) over the patch.

    x, q_trial: tips (trial deformations, before the clamp) ordered oldest first along axis 0,
    x increasing, any trailing shape. The trapezoid rule on the clamped deformation runs from
    the rearmost sticking tip to the leading edge (a, 0); behind that tip, over the rear
    sliding zone, the integral is exact (`_rear_edge`). sliding=False gives the same integrals without the clamp (the linear
    contact on the same tips).
    """
    a = p.a
    lead_shape = (1,) + x.shape[1:]
    x = np.concatenate([x, np.full(lead_shape, a)], axis=0)
    qt = np.concatenate([q_trial, np.zeros(lead_shape)], axis=0)
    q = clamp(p, x, qt)[0] if sliding else qt
    rear_edge = _rear_edge if sliding else _rear_edge_no_sliding
    inside = x >= -a
    # tip 1: the rearmost sticking tip inside (the leading edge (a, 0) sticks, so there is one)
    sticking = inside & (q == qt) if sliding else inside
    if x.ndim == 1:  # one instant (the simulator): plain floats are much faster
        i1 = int(np.argmax(sticking))
        i2 = min(i1 + 1, x.size - 1)
        behind = i1 > 0 and inside[i1 - 1]
        x_prev, sigma_run = (float(x[i1 - 1]), math.copysign(1.0, q[i1 - 1])) if behind else (-a, 0.0)
        args = (x_prev, sigma_run, float(x[i1]), float(q[i1]), float(x[i2]), float(q[i2]))
        rear_m, rear_f = rear_edge(p, caster_length, *args, xp=_Scalar)
        seg = slice(i1, None)
        xs, qs = x[seg], q[seg]
        f = (xs - caster_length) * qs
        dx = np.diff(xs)
        torque = rear_m + float(np.dot(dx, f[:-1] + f[1:])) / 2
        force = rear_f + float(np.dot(dx, qs[:-1] + qs[1:])) / 2
        return p.k * torque, p.k * force
    shape = x.shape[1:]
    x2d, q2d, s2d, in2d = (v.reshape(x.shape[0], -1) for v in (x, q, sticking, inside))
    cols = np.arange(x2d.shape[1])
    i1 = np.argmax(s2d, axis=0)
    i2 = np.minimum(i1 + 1, x2d.shape[0] - 1)
    ib = np.maximum(i1 - 1, 0)
    behind = (i1 > 0) & in2d[ib, cols]
    x_prev = np.where(behind, x2d[ib, cols], -a)
    sigma_run = np.where(behind, np.sign(q2d[ib, cols]), 0.0)
    rear_m, rear_f = rear_edge(p, caster_length, x_prev, sigma_run, x2d[i1, cols], q2d[i1, cols], x2d[i2, cols], q2d[i2, cols])
    front = np.arange(x2d.shape[0] - 1)[:, None] >= i1[None, :]  # segments ahead of tip 1
    dx = np.where(front, np.diff(x2d, axis=0), 0.0)
    f = (x2d - caster_length) * q2d
    torque = (rear_m + 0.5 * np.sum(dx * (f[:-1] + f[1:]), axis=0)).reshape(shape)
    force = (rear_f + 0.5 * np.sum(dx * (q2d[:-1] + q2d[1:]), axis=0)).reshape(shape)
    return p.k * torque, p.k * force


@dataclass
class TipState:
    """Tips in the patch for the simulator: anchors and travel since anchoring, oldest first."""

    x0: np.ndarray
    q0: np.ndarray
    psi0: np.ndarray
    s: np.ndarray

    @classmethod
    def straight_rolling(cls, p: ModelParameters, spacing: float) -> TipState:
        """Tips of straight rolling (ψ ≡ 0, q ≡ 0) every `spacing` metres across the patch."""
        n = int(np.ceil(2 * p.a / spacing)) + 1
        x = p.a - spacing * np.arange(n)[::-1]
        zeros = np.zeros(n)
        return cls(x0=x, q0=zeros.copy(), psi0=zeros.copy(), s=zeros.copy())

    def trial(self, caster_length, psi, ds=0.0):
        """(x, trial q) after a further travel ds at yaw ψ, rolling from the anchors."""
        return roll(caster_length, self.x0, self.q0, self.psi0, self.s + ds, psi)

    def advance(self, p: ModelParameters, caster_length, psi, ds):
        """Move on by ds at yaw ψ: re-anchor sliding tips, add a tip at the leading edge and
        drop the tips that have left the patch. Returns (x, q clamped, sliding)."""
        x, qt = self.trial(caster_length, psi, ds)
        q, sliding = clamp(p, x, qt)
        sliding &= x >= -p.a
        s = np.where(sliding, 0.0, self.s + ds)
        x0 = np.where(sliding, x, self.x0)
        q0 = np.where(sliding, q, self.q0)
        psi0 = np.where(sliding, psi, self.psi0)
        out = np.flatnonzero(x < -p.a)
        keep = slice(out[-1] + 1 if out.size else 0, None)
        self.x0 = np.append(x0[keep], p.a)
        self.q0 = np.append(q0[keep], 0.0)
        self.psi0 = np.append(psi0[keep], psi)
        self.s = np.append(s[keep], 0.0)
        return np.append(x[keep], p.a), np.append(q[keep], 0.0), np.append(sliding[keep], False)

    def torque(self, p: ModelParameters, caster_length, psi, ds=0.0) -> float:
        """Contact torque about the joint [N m] after a further travel ds at yaw ψ."""
        x, qt = self.trial(caster_length, psi, ds)
        return float(patch_integrals(p, caster_length, x, qt)[0])


@dataclass
class PeriodicContact:
    """Tips present at each mesh time of a periodic history: arrays of shape (ages, n),
    column i for t_i, oldest first. q is clamped, q_trial before the clamp."""

    x: np.ndarray
    q: np.ndarray
    q_trial: np.ndarray
    sliding: np.ndarray

    sliding_allowed: bool = True

    def integrals(self, p: ModelParameters, caster_length):
        """(torque [N m], lateral force [N]) at each mesh time."""
        return patch_integrals(p, caster_length, self.x, self.q_trial, self.sliding_allowed)


def periodic_contact(p: ModelParameters, towing_speed, caster_length, psi, period, sliding=True) -> PeriodicContact:
    """Deformation over one period of a periodic yaw history on a uniform mesh.

    psi: ψ at t_i = i T / n, i = 0..n-1 (periodic, ψ_n = ψ_0). A tip enters at every mesh time
    and is followed step by step (rolling, then the clamp with re-anchoring) until it has left;
    delays wrap around the period, also when 2a/V > T. sliding=False: no clamp (linear contact).
    """
    psi = np.asarray(psi, dtype=float)
    n = psi.size
    ds = towing_speed * period / n
    k = np.arange(n)  # entry index of each tip followed
    x0, q0, psi0, s = np.full(n, p.a), np.zeros(n), psi.copy(), np.zeros(n)
    xs, qts = [np.full(n, p.a)], [np.zeros(n)]
    # Follow until every tip has left. Yawing about the joint moves tips along x too, so the
    # number of steps is not simply 2a/ds.
    for j in range(1, 10 * int(np.ceil(2 * p.a / ds)) + 10):
        psi_now = psi[(k + j) % n]
        x, qt = roll(caster_length, x0, q0, psi0, s + ds, psi_now)
        if sliding:
            qc, slides = clamp(p, x, qt)
            slides &= x >= -p.a
            s = np.where(slides, 0.0, s + ds)
            x0, q0, psi0 = np.where(slides, x, x0), np.where(slides, qc, q0), np.where(slides, psi_now, psi0)
        else:
            s = s + ds
        xs.append(x)
        qts.append(qt)
        if np.all(x < -p.a):
            break
    xs, qts = np.array(xs), np.array(qts)
    ages = len(xs)
    # At mesh time i the tip of age j entered at i - j: gather, oldest (largest age) first.
    j = np.arange(ages)[::-1, None]
    entry = (np.arange(n)[None, :] - j) % n
    x, qt = xs[j, entry], qts[j, entry]
    q, slides = clamp(p, x, qt) if sliding else (qt, np.zeros(qt.shape, dtype=bool))
    return PeriodicContact(x=x, q=q, q_trial=qt, sliding=slides & (x >= -p.a), sliding_allowed=sliding)
