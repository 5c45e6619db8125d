"""The contact of the string with a brush tread, with sticking and sliding (docs/theory.md,
"String carcass with a brush tread"), on tips a spacing h apart.

Small angles: a tread tip at x in the patch has the lateral deflection y = G - (x - l) ψ from
the rim, G its ground position from the joint's path, fixed while it sticks. Its ground force
per unit length is f = k_t (y - v), v the carcass's deflection there, and

    v(x) = (1/k) ∫ g(x - x') f(x') dx',   g(x) = e^{-|x|/σ} / (2σ)

(the massless string of stiffness k against the rim and relaxation length σ, infinite: its
tails outside the patch are the exponentials of the glued string). A tip sticks while
|f| ≤ μ p(x), p = 3 F_z (1 - x²/a²) / (4a), and slides on the limit otherwise. The torque about
the joint is M = ∫ (x - l) f dx (the rim's springs along the whole string carry the ground's
forces).

Tips sit at s_j = (j + 1/2) h behind the leading edge (s = a - x), j = 0 .. n - 1 with
s_{n-1} < 2a: the stations of a step's middle, where the simulator's tips, a spacing h = V dt
apart, are on average during the step (the torque of a step is then second order in h). The
integrals are the trapezoid rule on them, opened by f = 0 at the leading edge (a tip enters
there undeformed: its tip where the carcass is) and closed by f at the rear edge extrapolated
from the last two tips, less the force a sliding zone narrower than the last interval takes
off (`rear_deficit`). Lengths in m, forces per length in N/m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_ACTIVE_SET_ROUNDS = 60


@dataclass
class TreadPatch:
    """The tips' stations and the operators on them at one caster length l [m] (spacing h [m])."""

    x: np.ndarray  # stations [m], leading edge first
    weight: np.ndarray  # trapezoid weights [m], the rear edge's value extrapolated
    arm: np.ndarray  # x - l [m]
    limit: np.ndarray  # μ p(x) [N/m]
    influence: np.ndarray  # v = influence @ f [m per N/m]
    inverse: np.ndarray  # (1 + k_t influence)^-1
    rear_influence: np.ndarray  # v per unit force [N] taken off at the rear edge [m/N]
    lead: tuple  # (row, rear term): v at the leading edge x = a from f and the rear deficit
    lead_arm: float  # a - l [m]
    rear_arm: float  # -a - l [m]
    gap: float  # the last interval, from the rearmost tip to the rear edge [m]
    spacing: float
    rear_slope: float  # μ p' at the rear edge [N/m²]
    k_tread: float
    sliding: bool

    @classmethod
    def build(cls, p, spacing: float, caster_length: float, sliding: bool = True) -> TreadPatch:
        L, h = 2.0 * p.a, float(spacing)
        n = max(int(np.ceil(L / h - 0.5 - 1e-9)), 3)  # tips at s = (j + 1/2) h < L
        h = min(h, L / (n - 0.5) * (1 - 1e-12))
        s = (np.arange(n) + 0.5) * h
        gap = L - s[-1]
        # trapezoid weights from f = 0 at the leading edge, closed by f at the rear edge
        # extrapolated from the last two tips
        w = np.full(n, h)
        w[0] = 3 * h / 4
        w[-1] = h / 2 + gap + gap**2 / (2 * h)
        w[-2] -= gap**2 / (2 * h)
        x = p.a - s
        limit = 3.0 * p.mu * p.Fz / (4.0 * p.a) * np.maximum(1.0 - (x / p.a) ** 2, 0.0)

        def kernel(at):  # the carcass at stations `at` per unit force at the tips [m per N/m]
            return np.exp(-np.abs(np.asarray(at)[..., None] - x) / p.sigma) / (2.0 * p.sigma * p.k) * w

        G = kernel(x)
        rear = -np.exp(-np.abs(x + p.a) / p.sigma) / (2.0 * p.sigma * p.k)
        inverse = np.linalg.inv(np.eye(n) + p.k_tread * G)
        slope = 3.0 * p.mu * p.Fz / (2.0 * p.a**2)
        # at the step's end the tips are half a spacing behind their stations: the carcass at the
        # leading edge then is the stations' at half a spacing ahead of it
        ahead = p.a + h / 2
        lead = kernel(ahead), -np.exp(-(ahead + p.a) / p.sigma) / (2.0 * p.sigma * p.k)
        return cls(
            x,
            w,
            x - caster_length,
            limit,
            G,
            inverse,
            rear,
            lead,
            p.a - caster_length,
            -p.a - caster_length,
            gap,
            h,
            slope,
            p.k_tread,
            sliding,
        )

    @property
    def size(self) -> int:
        return self.x.size

    def rear_value(self, f) -> float:
        """f at the rear edge extrapolated from the last two tips [N/m]."""
        return f[-1] + self.gap / self.spacing * (f[-1] - f[-2])

    def rear_deficit(self, f) -> float:
        """The force [N] the last interval's sliding zone takes off: the line through the
        last tip and the extrapolated edge value against the limit there, which falls to zero at
        the edge (its slope μ p'), integrated exactly where the zone lies inside the interval
        (a zone narrower than a spacing, as at small amplitude); signed as the force."""
        end = self.rear_value(f)
        if not self.sliding or end == 0.0 or np.sign(end) != np.sign(f[-1]) and f[-1] != 0.0:
            return 0.0
        over_start = abs(f[-1]) - self.rear_slope * self.gap
        over_end = abs(end)
        if over_start >= 0.0:  # the last tip slides: its own clamp resolves the zone
            return 0.0
        return float(np.sign(end) * over_end**2 * self.gap / (2.0 * (over_end - over_start)))

    def forces(self, y, slipping=None):
        """(f [N/m], slipping mask, rear deficit [N]) for tip deflections y [m]: every tip sticks
        where its force stays inside the limit, the others slide on it (an active set: the
        sliding tips' forces fixed at ±limit, the sticking ones' solved; tips move between the
        sets until none violates its side), and the last interval's sub-spacing zone takes its
        force off the rear edge (`rear_deficit`). slipping: the previous set, to start from."""
        n = y.size
        slip = np.zeros(n, dtype=bool) if slipping is None or not self.sliding else slipping.copy()
        sign = np.zeros(n)
        rear = 0.0
        for _ in range(MAX_ACTIVE_SET_ROUNDS):
            f = self._solve_with(y - rear * self.rear_influence, slip, sign)
            if not self.sliding:
                return f, slip, 0.0
            # the force each tip would carry sticking: beyond its limit it slides that way
            trial = self.k_tread * (y - rear * self.rear_influence - self.influence @ f)
            new = np.abs(trial) > self.limit
            new_sign = np.sign(trial)
            new_rear = self.rear_deficit(f)
            settled = np.array_equal(new, slip) and np.array_equal(new_sign[slip], sign[slip])
            if settled and abs(new_rear - rear) <= 1e-10 * (abs(rear) + self.rear_slope * self.spacing**2 * 1e-6):
                return f, slip, rear
            slip, sign, rear = new, np.where(new, new_sign, sign), new_rear
        return f, slip, rear

    def _solve_with(self, y, slip, sign):
        """f with the sliding tips on their limits and the others sticking: (1 + k_t G)_SS f_S =
        k_t (y_S - G_SQ f_Q) by the full inverse's Schur complement on the few sliding tips Q,
        O(n²) for any sliding set."""
        fixed = slip
        f = np.where(fixed, sign * self.limit, 0.0)
        r = self.k_tread * (y - self.influence @ f)
        r[fixed] = 0.0
        u = self.inverse @ r
        if not fixed.any():
            return u
        q = np.flatnonzero(fixed)
        correction = self.inverse[:, q] @ np.linalg.solve(self.inverse[np.ix_(q, q)], u[q])
        return np.where(fixed, f, u - correction)

    def torque(self, f, rear=0.0) -> float:
        """M = ∫ (x - l) f dx [N m], less the rear deficit's moment."""
        return float(np.dot(self.weight * self.arm, f) - rear * self.rear_arm)

    def carcass(self, f, rear=0.0):
        """v at the tips [m]."""
        return self.influence @ f + rear * self.rear_influence

    def leading_carcass(self, f, rear=0.0) -> float:
        """v at the leading edge x = a [m] at the step's end: where a tip enters."""
        return float(self.lead[0] @ f + rear * self.lead[1])
