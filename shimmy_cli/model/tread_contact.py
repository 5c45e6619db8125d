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
off (`tread_kernels._rear_deficit`). Lengths in m, forces per length in N/m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import tread_kernels as kernels


def stations(p, spacing: float) -> np.ndarray:
    """s = (j + 1/2) h < 2a [m] behind the leading edge, at least three: the tips' stations."""
    L = 2.0 * p.a
    n = max(int(np.ceil(L / spacing - 0.5 - 1e-9)), 3)
    return (np.arange(n) + 0.5) * min(spacing, L / (n - 0.5) * (1 - 1e-12))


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
        L = 2.0 * p.a
        s = stations(p, float(spacing))
        n, h = s.size, 2.0 * s[0]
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

    @property
    def operators(self) -> tuple:
        """What the compiled loops take (`tread_kernels`)."""
        return (
            self.arm,
            self.limit,
            self.influence,
            self.inverse,
            self.rear_influence,
            self.gap,
            self.spacing,
            self.rear_slope,
            self.k_tread,
            self.sliding,
        )

    def forces(self, y, slipping=None, sign=None):
        """(f [N/m], slipping mask, rear deficit [N]) for tip deflections y [m]: every tip sticks
        where its force stays inside the limit, the others slide on it (an active set: the
        sliding tips' forces fixed at ±limit, the sticking ones' solved; tips move between the
        sets until none violates its side), and a sliding zone narrower than the last interval
        takes its force off the rear edge: the line from the last tip to the extrapolated edge
        value against the limit, which falls to zero there with slope μ p', integrated exactly
        (`tread_kernels`). slipping, sign: the previous set and its directions, to start from."""
        n = y.size
        slip = np.zeros(n, dtype=bool) if slipping is None or not self.sliding else np.array(slipping, dtype=bool)
        sign = np.zeros(n) if sign is None else np.array(sign, dtype=float)
        _, limit, influence, inverse, rear_influence, gap, h, slope, kt, sliding = self.operators
        y = np.ascontiguousarray(y, dtype=float)
        f, rear = kernels.forces(y, slip, sign, limit, influence, inverse, rear_influence, gap, h, slope, kt, sliding)
        return f, slip, rear

    @property
    def weight_arm(self) -> np.ndarray:
        return self.weight * self.arm

    def torque(self, f, rear=0.0) -> float:
        """M = ∫ (x - l) f dx [N m], less the rear deficit's moment."""
        return float(kernels.torque(f, rear, self.weight_arm, self.rear_arm))

    def carcass(self, f, rear=0.0):
        """v at the tips [m]."""
        return self.influence @ f + rear * self.rear_influence

    def leading_carcass(self, f, rear=0.0) -> float:
        """v at the leading edge x = a [m] at the step's end: where a tip enters."""
        return float(self.lead[0] @ f + rear * self.lead[1])
