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


def _antiderivatives(p: ModelParameters, l, x, m, c, kind):
    """(∫ (x - l) f dx, ∫ f dx) at x (antiderivatives) of f = m x + c (kind 0), f = +L (kind 1)
    or f = -L (kind -1), L = N (a² - x²)."""
    N, a2 = p.sliding_coefficient, p.a**2
    lin_m = x * x * (m * x / 3 + (c - l * m) / 2) - l * c * x
    lin_f = x * (m * x / 2 + c)
    lim_m = N * (x * x * (a2 / 2 - x * x / 4 + l * x / 3) - l * a2 * x)
    lim_f = N * x * (a2 - x * x / 3)
    if np.isscalar(kind) and kind == 0:
        return lin_m, lin_f
    return np.where(kind == 0, lin_m, kind * lim_m), np.where(kind == 0, lin_f, kind * lim_f)


def segment_integrals(p: ModelParameters, l, xa, ga, xb, gb, sliding=True, clip_rear=None, gradients=False):
    """Exact ∫ (x - l) q dx and ∫ q dx over segments [xa, xb] ∩ [-a, a] (arrays, one shape)
    where q is the line g through (xa, ga), (xb, gb) clamped to the sliding limits ±L(x)
    (sliding=False: the line itself). clip_rear: where False the segment is extended back to
    x = -a (the rearmost segment when no tip has left the patch yet).

    The line of trial deformations, clamped point by point, is continuous in the tips' states,
    so the torque is too: a tip starting to slide changes no integral by a jump. With
    gradients=True also returns ∂moment/∂(xa, ga, xb, gb).
    """
    a, N = p.a, p.sliding_coefficient
    width = xb - xa
    ok = width > 1e-15
    width = np.where(ok, width, 1.0)
    m = (gb - ga) / width
    c = ga - m * xa
    lo = np.maximum(xa, -a) if clip_rear is None else np.where(clip_rear, np.maximum(xa, -a), -a)
    hi = np.minimum(xb, a)
    ok &= hi > lo
    hi = np.where(ok, hi, lo)
    mw, fw = _antiderivatives(p, l, hi, m, c, 0)
    mu, fu = _antiderivatives(p, l, lo, m, c, 0)
    moment, force = mw - mu, fw - fu
    P1 = (hi * hi - lo * lo) / 2 - l * (hi - lo)  # ∫ (x - l) over the unclamped part
    P2 = (hi**3 - lo**3) / 3 - l * (hi * hi - lo * lo) / 2  # ∫ x (x - l)
    if sliding:
        # L - |g| is concave on a segment: the clamp acts inside it only if it acts at an end
        def outside(x):
            return np.abs(m * x + c) > N * np.maximum(a * a - x * x, 0.0)

        active = np.flatnonzero(ok & (outside(lo) | outside(hi)))
        if active.size:
            sub = _clamped_pieces(p, l, m.flat[active], c.flat[active], lo.flat[active], hi.flat[active])
            for full, part in zip((moment, force, P1, P2), sub, strict=True):
                full.flat[active] = part
    moment, force = np.where(ok, moment, 0.0), np.where(ok, force, 0.0)
    if not gradients:
        return moment, force
    # Only the unclamped pieces depend on the tips (the break points cost nothing: the
    # integrand is continuous there); the ends add a boundary term where they are the tips.
    d_ga = (xb * P1 - P2) / width
    d_gb = (P2 - xa * P1) / width
    d_xa, d_xb = -m * d_ga, -m * d_gb

    def q_at(x):
        g = m * x + c
        L = N * np.maximum(a * a - x * x, 0.0)
        return np.clip(g, -L, L) if sliding else g

    d_xa = d_xa - np.where(lo == xa, (xa - l) * q_at(xa), 0.0)
    d_xb = d_xb + np.where(hi == xb, (xb - l) * q_at(xb), 0.0)
    grads = [np.where(ok, v, 0.0) for v in (d_xa, d_ga, d_xb, d_gb)]
    return moment, force, grads


def _clamped_pieces(p: ModelParameters, l, m, c, lo, hi):
    """(moment, force, P1, P2) over [lo, hi] of the line m x + c clamped to ±L (1-D arrays of
    segments), each piece integrated exactly; P1, P2 = ∫ (x - l), ∫ x (x - l) over the unclamped
    piece (for the gradients).

    g - L = N x² + m x + c - N a² is negative between its roots and g + L positive between its
    roots, so the line lies within ±L on one interval (the intersection), clamped to one sign
    before it and to one sign after it: three pieces at most."""
    a, N = p.a, p.sliding_coefficient
    d_up = m * m - 4 * N * (c - N * a * a)
    d_dn = m * m + 4 * N * (c + N * a * a)
    r_up, r_dn = np.sqrt(np.maximum(d_up, 0.0)), np.sqrt(np.maximum(d_dn, 0.0))
    start = np.maximum(-m - r_up, m - r_dn) / (2 * N)
    end = np.minimum(-m + r_up, m + r_dn) / (2 * N)
    empty = (d_up <= 0) | (d_dn <= 0) | (start >= end)
    p1 = np.where(empty, hi, np.clip(start, lo, hi))
    p2 = np.where(empty, hi, np.clip(end, lo, hi))
    moment = force = 0.0
    for u, w, kind in ((lo, p1, None), (p1, p2, 0), (p2, hi, None)):
        if kind is None:  # the clamp's sign from the line at the piece's middle
            kind = np.where(m * (0.5 * (u + w)) + c > 0, 1, -1)
        mw, fw = _antiderivatives(p, l, w, m, c, kind)
        mu, fu = _antiderivatives(p, l, u, m, c, kind)
        moment, force = moment + (mw - mu), force + (fw - fu)
    P1 = (p2 * p2 - p1 * p1) / 2 - l * (p2 - p1)
    P2 = (p2**3 - p1**3) / 3 - l * (p2 * p2 - p1 * p1) / 2
    return moment, force, P1, P2


REAR_RAMP = 0.1  # the rear blend reaches the extrapolated line once r is 10 % of a spacing out


def rear_values(p: ModelParameters, x, qt):
    """The trial deformations with the rear tip's replaced for the integrals, and the indices.

    x, qt: (rows, columns), oldest first, the leading edge last. In the rear segment, from the
    last tip that left the patch (r) to the first inside (f), the value at r is blended from
    r's own trial (its clamped history) towards the line through f and f + 1 extrapolated to
    x_r (the sticking deformation beyond the rearmost tips, which locates a rear sliding zone
    narrower than a tip spacing), with the weight β = share of the segment outside the patch
    over REAR_RAMP (then 1): β = 0 when r has just left, so nothing jumps when a tip leaves. Returns (values, r, f,
    columns with a rear segment, β, λ) with λ = (x_r - x_f) / (x_{f+1} - x_f).
    """
    a = p.a
    rows, cols = x.shape
    c = np.arange(cols)
    f = np.argmax(x >= -a, axis=0)
    has = f >= 1
    f1 = np.minimum(f + 1, rows - 1)
    r = np.maximum(f - 1, 0)
    xr, xf, xf1 = x[r, c], x[f, c], x[f1, c]
    span = np.where(has, xf - xr, 1.0)
    beta = np.where(has, np.clip((-a - xr) / (REAR_RAMP * np.maximum(span, 1e-15)), 0.0, 1.0), 0.0)
    lam = (xr - xf) / np.where(xf1 > xf, xf1 - xf, 1.0)
    extrapolated = qt[f, c] + lam * (qt[f1, c] - qt[f, c])
    values = qt.copy()
    values[r[has], c[has]] = (qt[r, c] + beta * (extrapolated - qt[r, c]))[has]
    return values, r, f, has, beta, lam


def patch_integrals(p: ModelParameters, caster_length, x, q_trial, sliding=True):
    """(torque k ∫ (x - l) q dx [N m], lateral force k ∫ q dx [N]) over the patch.

    x, q_trial: tips (trial deformations, before the clamp) ordered oldest first along axis 0,
    x increasing, any trailing shape; the tip that has last left the patch (x < -a), where
    there is one, closes the rear segment (`rear_values`). Between tips q is the line through
    their trial deformations clamped to the sliding limits, integrated exactly
    (`segment_integrals`), up to the leading edge (a, 0). sliding=False: the same without the
    clamp (the linear contact on the same tips).
    """
    if x.ndim == 1:  # one instant (the simulator's hot path)
        return _patch_integrals_1d(p, caster_length, x, q_trial, sliding)
    shape = x.shape[1:]
    x2 = np.concatenate([x.reshape(x.shape[0], -1), np.full((1, int(np.prod(shape))), p.a)], axis=0)
    qt2 = np.concatenate([q_trial.reshape(x.shape[0], -1), np.zeros((1, x2.shape[1]))], axis=0)
    values = rear_values(p, x2, qt2)[0]
    clip_rear = np.ones(x2[:-1].shape, dtype=bool)
    clip_rear[0] = x2[0] < -p.a  # no tip behind the patch yet: extend the rearmost segment to -a
    moment, force = segment_integrals(p, caster_length, x2[:-1], values[:-1], x2[1:], values[1:], sliding, clip_rear)
    return p.k * np.sum(moment, axis=0).reshape(shape), p.k * np.sum(force, axis=0).reshape(shape)


def _clamped_piece(p: ModelParameters, l, xa, ga, xb, gb):
    """(moment, force) of one segment, in floats: `_clamped_pieces` without arrays."""
    a, N = p.a, p.sliding_coefficient
    m = (gb - ga) / (xb - xa)
    c = ga - m * xa
    pts = [xa, xb]
    for sgn in (1.0, -1.0):
        disc = m * m - 4 * N * (sgn * c - N * a * a)
        if disc > 0:
            root = math.sqrt(disc)
            pts += [min(max((-sgn * m - root) / (2 * N), xa), xb), min(max((-sgn * m + root) / (2 * N), xa), xb)]
    pts.sort()
    moment = force = 0.0
    for u, w in zip(pts[:-1], pts[1:], strict=True):
        if w <= u:
            continue
        mid = 0.5 * (u + w)
        lim = N * max(a * a - mid * mid, 0.0)
        g = m * mid + c
        if abs(g) <= lim:  # on the line
            moment += w * w * (m * w / 3 + (c - l * m) / 2) - l * c * w - (u * u * (m * u / 3 + (c - l * m) / 2) - l * c * u)
            force += w * (m * w / 2 + c) - u * (m * u / 2 + c)
        else:
            sgn = 1.0 if g > 0 else -1.0
            moment += sgn * N * (w * w * (a * a / 2 - w * w / 4 + l * w / 3) - l * a * a * w)
            moment -= sgn * N * (u * u * (a * a / 2 - u * u / 4 + l * u / 3) - l * a * a * u)
            force += sgn * N * (w * (a * a - w * w / 3) - u * (a * a - u * u / 3))
    return moment, force


def _patch_integrals_1d(p: ModelParameters, l, x, q_trial, sliding):
    """`patch_integrals` at one instant, the same numbers in fewer array operations: the
    segments that the clamp does not touch by Simpson's rule (exact for the line), the others by
    `_clamped_pieces`."""
    a, N = p.a, p.sliding_coefficient
    xs, gs = np.append(x, a), np.append(q_trial, 0.0)
    f = int(np.searchsorted(xs, -a))  # the first tip inside
    if f >= 1 and f + 1 < xs.size:  # rear_values for one column, in floats
        xr, xf, xf1 = float(xs[f - 1]), float(xs[f]), float(xs[f + 1])
        tr, tf, tf1 = float(gs[f - 1]), float(gs[f]), float(gs[f + 1])
        beta = min(max((-a - xr) / (REAR_RAMP * max(xf - xr, 1e-15)), 0.0), 1.0)
        lam = (xr - xf) / (xf1 - xf) if xf1 > xf else 0.0
        gs[f - 1] = tr + beta * (tf + lam * (tf1 - tf) - tr)
    start = max(f - 1, 0)
    xs, gs = xs[start:], gs[start:]
    # the rear segment cut at (or extended to) x = -a along its own line
    g_edge = gs[0] + (gs[1] - gs[0]) * (-a - xs[0]) / (xs[1] - xs[0]) if xs[1] > xs[0] else gs[0]
    xs[0], gs[0] = -a, g_edge
    xa, xb, ga, gb = xs[:-1], xs[1:], gs[:-1], gs[1:]
    w = xb - xa
    seg_m = w * ((xa - l) * (2 * ga + gb) + (xb - l) * (ga + 2 * gb)) / 6
    seg_f = w * (ga + gb) / 2
    if sliding:
        out = np.abs(gs) > N * np.maximum(a * a - xs * xs, 0.0)
        act = np.flatnonzero((out[:-1] | out[1:]) & (w > 1e-15))
        if 0 < act.size <= 4:
            for i in act.tolist():
                seg_m[i], seg_f[i] = _clamped_piece(p, l, float(xa[i]), float(ga[i]), float(xb[i]), float(gb[i]))
        elif act.size:
            m = (gb[act] - ga[act]) / w[act]
            c = ga[act] - m * xa[act]
            seg_m[act], seg_f[act] = _clamped_pieces(p, l, m, c, xa[act], xb[act])[:2]
    return p.k * float(np.sum(seg_m)), p.k * float(np.sum(seg_f))


@dataclass
class TipState:
    """Tips in the patch for the simulator: anchors and travel since anchoring, oldest first.
    The tip that left the patch last is kept: it closes the rear segment of the integrals."""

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
        drop the tips that have left the patch but the last of them. Returns (x, q clamped,
        sliding)."""
        x, qt = self.trial(caster_length, psi, ds)
        q, sliding = clamp(p, x, qt)
        sliding &= x >= -p.a
        s = np.where(sliding, 0.0, self.s + ds)
        x0 = np.where(sliding, x, self.x0)
        q0 = np.where(sliding, q, self.q0)
        psi0 = np.where(sliding, psi, self.psi0)
        out = np.flatnonzero(x < -p.a)
        keep = slice(out[-1] if out.size else 0, None)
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
