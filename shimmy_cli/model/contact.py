"""Brush-tyre contact with sticking and sliding: tip kinematics, the sliding clamp, the torque.

Conventions (docs/theory.md): caster frame x forward along the wheel plane, joint at x = l,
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

from dataclasses import dataclass, replace

import numpy as np

from ..kernel_cache import compiled


def roll(caster_length, x0, q0, psi0, s, psi):
    """Sticking kinematics: caster coordinates (x, q) of tips with anchors (x0, q0, ψ0), travel s, yaw ψ."""
    d = psi - psi0
    cd, sd = np.cos(d), np.sin(d)
    rel = x0 - caster_length
    x = caster_length - s * np.cos(psi) + rel * cd + q0 * sd
    q = s * np.sin(psi) - rel * sd + q0 * cd
    return x, q


def sliding_limit(p, x):
    """s+(x) = N (a² - x²) inside the patch, 0 outside [m]."""
    return p.sliding_coefficient * np.maximum(p.a**2 - x**2, 0.0)


def clamp(p, x, q):
    """(q clamped to the sliding limits, mask of sliding tips)."""
    lim = sliding_limit(p, x)
    qc = np.minimum(np.maximum(q, -lim), lim)
    return qc, qc != q


def as_kernel_array(a, dtype=float) -> np.ndarray:
    """a as a C-contiguous, writable array (copied only where it is not): numba compiles a
    separate version of a kernel for read-only or strided arrays (Parquet columns are
    read-only), which `make setup`'s warm-up does not compile, so every worker would."""
    a = np.ascontiguousarray(a, dtype=dtype)
    return a if a.flags.writeable else a.copy()


def segment_integrals(p, l, xa, ga, xb, gb, sliding=True, clip_rear=None, gradients=False):
    """Exact ∫ (x - l) q dx and ∫ q dx over segments [xa, xb] ∩ [-a, a] (arrays, one shape)
    where q is the line g through (xa, ga), (xb, gb) clamped to the sliding limits ±L(x)
    (sliding=False: the line itself). clip_rear: where False the segment is extended back to
    x = -a (the rearmost segment when no tip has left the patch yet).

    The line of trial deformations, clamped point by point, is continuous in the tips' states,
    so the torque is too: a tip starting to slide changes no integral by a jump. With
    gradients=True also returns ∂moment/∂(xa, ga, xb, gb). The loop over segments is compiled
    (`contact_kernels.segment_integrals`).
    """
    xa, ga, xb, gb = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (xa, ga, xb, gb)))
    shape = xa.shape
    clip = np.ones(shape, dtype=bool) if clip_rear is None else np.broadcast_to(clip_rear, shape)
    flat = [as_kernel_array(np.ravel(v)) for v in (xa, ga, xb, gb)]
    moment, force, *grads = compiled("contact").segment_integrals(
        p.a, p.sliding_coefficient, float(l), *flat, bool(sliding), as_kernel_array(np.ravel(clip), bool), bool(gradients)
    )
    if not gradients:
        return moment.reshape(shape), force.reshape(shape)
    return moment.reshape(shape), force.reshape(shape), [g.reshape(shape) for g in grads]


REAR_RAMP = 0.1  # the rear blend reaches the extrapolated line once r is 10 % of a spacing out


def rear_values(p, x, qt):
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


def patch_integrals(p, caster_length, x, q_trial, sliding=True):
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


def _patch_integrals_1d(p, l, x, q_trial, sliding):
    """`patch_integrals` at one instant (the simulator's hot path), compiled."""
    x, g = as_kernel_array(x), as_kernel_array(q_trial)
    moment, force = compiled("contact").instant_integrals(p.a, p.sliding_coefficient, float(l), x, g, bool(sliding), REAR_RAMP)
    return p.k * moment, p.k * force


@dataclass
class TipState:
    """Tips in the patch for the simulator: anchors and travel since anchoring, oldest first.
    The tip that left the patch last is kept: it closes the rear segment of the integrals."""

    x0: np.ndarray
    q0: np.ndarray
    psi0: np.ndarray
    s: np.ndarray

    @classmethod
    def straight_rolling(cls, p, spacing: float) -> TipState:
        """Tips of straight rolling (ψ ≡ 0, q ≡ 0) every `spacing` metres across the patch."""
        n = int(np.ceil(2 * p.a / spacing)) + 1
        x = p.a - spacing * np.arange(n)[::-1]
        zeros = np.zeros(n)
        return cls(x0=x, q0=zeros.copy(), psi0=zeros.copy(), s=zeros.copy())

    def trial(self, caster_length, psi, ds=0.0):
        """(x, trial q) after a further travel ds at yaw ψ, rolling from the anchors."""
        return roll(caster_length, self.x0, self.q0, self.psi0, self.s + ds, psi)

    def advance(self, p, caster_length, psi, ds):
        """Move on by ds at yaw ψ: re-anchor sliding tips, add a tip at the leading edge and
        drop the tips that have left the patch but the last of them. Returns (x, q clamped,
        sliding)."""
        self.x0, self.q0, self.psi0, self.s, x, q, sliding = compiled("contact").advance_tips(
            p.a, p.sliding_coefficient, float(caster_length), self.x0, self.q0, self.psi0, self.s, float(psi), float(ds)
        )
        return x, q, sliding

    def torque(self, p, caster_length, psi, ds=0.0) -> float:
        """Contact torque about the joint [N m] after a further travel ds at yaw ψ."""
        l, travel = float(caster_length), self.s + ds
        moment = compiled("contact").tips_torque(
            p.a, p.sliding_coefficient, l, self.x0, self.q0, self.psi0, travel, float(psi), True, REAR_RAMP
        )
        return p.k * moment


@dataclass
class PeriodicContact:
    """Tips present at each mesh time of a periodic history: arrays of shape (ages, n),
    column i for t_i, oldest first. q is clamped, q_trial before the clamp."""

    x: np.ndarray
    q: np.ndarray
    q_trial: np.ndarray
    sliding: np.ndarray

    sliding_allowed: bool = True

    def integrals(self, p, caster_length):
        """(torque [N m], lateral force [N]) at each mesh time."""
        return patch_integrals(p, caster_length, self.x, self.q_trial, self.sliding_allowed)


def periodic_integrals(p, towing_speed, caster_length, psi, period, sliding=True, odd=False):
    """(torque [N m], lateral force [N]) at each mesh time of a periodic yaw history: the
    integrals of `periodic_contact` (`PeriodicContact.integrals`) in one compiled pass.
    odd=True: ψ is odd over half a period (an even number of points, ψ[k + n/2] = -ψ[k]
    exactly), and half the work is done (the second half is the mirror image)."""
    psi = as_kernel_array(psi)
    if odd and (psi.size % 2 or not np.array_equal(psi[psi.size // 2 :], -psi[: psi.size // 2])):
        raise ValueError("odd=True needs an even number of points with psi[k + n/2] = -psi[k]")
    ds = towing_speed * period / psi.size
    if sliding and not odd:  # the collocation residual's: its tips kept for the Jacobian at the same orbit
        moment, force = _followed(p, caster_length, psi, ds)[:2]
        return p.k * moment, p.k * force
    moment, force = compiled("contact").periodic_integrals(
        p.a,
        p.sliding_coefficient,
        float(caster_length),
        psi,
        float(ds),
        bool(sliding),
        _max_steps(p, ds),
        REAR_RAMP,
        bool(odd),
    )
    return p.k * moment, p.k * force


_LAST: list = [None, None]  # (key, (moment, force, xs, qts)) of the last `_followed`


def _followed(p, caster_length, psi, ds):
    """(moment, force, xs, qts) of a periodic yaw history with sliding (`kernels.followed_integrals`),
    psi contiguous, ds the travel per mesh step [m]. The last result is kept: Newton evaluates
    the residual and then the Jacobian at the same orbit, and both follow the same tips (a
    tenth of the two kernels' cost)."""
    key = (p.a, p.sliding_coefficient, float(caster_length), float(ds), psi.tobytes())
    if _LAST[0] != key:
        out = compiled("contact").followed_integrals(
            p.a, p.sliding_coefficient, float(caster_length), psi, float(ds), _max_steps(p, ds), REAR_RAMP
        )
        _LAST[:] = [key, out]
    return _LAST[1]


def followed_tips(p, caster_length, psi, ds):
    """(x, trial q) of the tips of a periodic yaw history with sliding (row = age, column =
    entry time, as `follow_tips`), from the last residual's pass where it was at this history."""
    return _followed(p, caster_length, psi, ds)[2:]


def _max_steps(p, ds) -> int:
    # Follow until every tip has left. Yawing about the joint moves tips along x too, so the
    # number of steps is not simply 2a/ds.
    return 10 * int(np.ceil(2 * p.a / ds)) + 10


GRAZE = 0.01  # sliding whose kind changes with the limits scaled by 1 ± GRAZE is grazing
CONTACT_KINDS = ("sticking", "sliding", "resticking", "grazing")


def contact_kind(p, towing_speed, caster_length, psi, period) -> str:
    """How the patch slides over one period of the periodic yaw history ψ (mesh values), one of
    CONTACT_KINDS: "sticking" (no tip in the patch slides); "sliding" (each tip that starts to
    slide slides until it leaves: the zones' edges move smoothly); "resticking" (a tip slides
    and sticks again inside the patch: a zone retreats over it, and the deformation has a slope
    kink where re-stuck material meets material that never slid, carried with the tips: the
    orbit is not smooth in time, and the collocation's multipliers converge at first order
    there, docs/methods/floquet.md); "grazing" (the kind changes with the sliding limits scaled
    by 1 ± GRAZE: a zone just appearing or just retreating)."""
    psi = as_kernel_array(psi)
    ds = towing_speed * period / psi.size
    kinds = [_sliding_kind(p, caster_length, psi, ds, scale) for scale in (1.0 - GRAZE, 1.0, 1.0 + GRAZE)]
    return kinds[1] if len(set(kinds)) == 1 else "grazing"


def _sliding_kind(p, caster_length, psi, ds, scale: float) -> str:
    """`contact_kind`'s answer with the sliding limits scaled by `scale` (the limits are linear
    in mu: the tips followed with mu scaled)."""
    p = replace(p, mu=p.mu * scale)
    xs, qts = compiled("contact").follow_tips(
        p.a, p.sliding_coefficient, float(caster_length), psi, float(ds), True, _max_steps(p, ds)
    )
    inside = xs > -p.a  # row = age, column = entry time: each column one tip's life
    slides = inside & clamp(p, xs, qts)[1]
    if not slides.any():
        return "sticking"
    return "resticking" if (slides[:-1] & ~slides[1:] & inside[1:]).any() else "sliding"


def periodic_contact(p, towing_speed, caster_length, psi, period, sliding=True) -> PeriodicContact:
    """Deformation over one period of a periodic yaw history on a uniform mesh.

    psi: ψ at t_i = i T / n, i = 0..n-1 (periodic, ψ_n = ψ_0). A tip enters at every mesh time
    and is followed step by step (rolling, then the clamp with re-anchoring) until it has left;
    delays wrap around the period, also when 2a/V > T. sliding=False: no clamp (linear contact).
    """
    psi = as_kernel_array(psi)
    n = psi.size
    ds = towing_speed * period / n
    xs, qts = compiled("contact").follow_tips(
        p.a, p.sliding_coefficient, float(caster_length), psi, float(ds), bool(sliding), _max_steps(p, ds)
    )
    ages = len(xs)
    # At mesh time i the tip of age j entered at i - j: gather, oldest (largest age) first.
    j = np.arange(ages)[::-1, None]
    entry = (np.arange(n)[None, :] - j) % n
    x, qt = xs[j, entry], qts[j, entry]
    q, slides = clamp(p, x, qt) if sliding else (qt, np.zeros(qt.shape, dtype=bool))
    return PeriodicContact(x=x, q=q, q_trial=qt, sliding=slides & (x >= -p.a), sliding_allowed=sliding)
