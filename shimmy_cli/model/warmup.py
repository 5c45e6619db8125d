"""Compile the numba kernels (the contact model's, `contact_kernels`, and the chart's reduced
characteristic, `numerics.characteristic_kernels`) into their on-disk cache (`__pycache__`).

numba compiles a kernel on its first call in each process and caches the machine code next to
the source; on a fresh machine (or after an edit of a kernel module) every worker process
of the first run would compile the same kernels at once, about 10 s each. `make setup` runs
this once: `python -m shimmy_cli.model.warmup`. Every kernel is called on a tiny problem with
the argument types the stages use.
"""

from __future__ import annotations

import time

import numpy as np

from ..kernel_cache import GROUPS
from . import contact, contact_jacobian, linear
from . import simulate as sim
from .parameters import ModelParameters

# seed Table 1 with the damping of paper-damped (any parameters compile the same code)
TABLE_1 = ModelParameters(mass=5.236, J_C=0.164, lC_over_l=1.0, k=240000.0, Fz=51.3651, mu=1.0, a=0.05, b_t=0.61)


def compile_kernels(p: ModelParameters = TABLE_1, groups=GROUPS) -> float:
    """Call every kernel of the groups (`kernel_cache.GROUPS`: "chart", "contact", "tread")
    once, compiling it or loading it from the cache; returns the seconds taken."""
    t0 = time.perf_counter()
    V, l, T = 0.7, 0.15, 0.14
    if "contact" in groups:
        half = 0.05 * np.cos(2 * np.pi * np.arange(20) / 40)
        psi = np.concatenate([half, -half])  # odd over half a period, exactly
        for sliding in (True, False):
            contact.periodic_integrals(p, V, l, psi, T, sliding=sliding)
        contact.periodic_integrals(p, V, l, psi, T, odd=True)
        contact.periodic_contact(p, V, l, psi, T).integrals(p, l)  # follow_tips, segment_integrals
        contact_jacobian.torque_jacobian(p, V, l, psi, T)
        contact_jacobian.torque_delay_jacobian(p, V, l, psi, T)
        sim.simulate(p, V, l, 0.05, psi0=0.05)  # the Runge-Kutta loop and its tip kernels
        tips = contact.TipState.straight_rolling(p, 1e-3)
        tips.advance(p, l, 0.01, 1e-3)
        tips.torque(p, l, 0.01)
        contact.patch_integrals(p, l, tips.x0, np.zeros(tips.x0.size))  # one instant
    if "tread" in groups:
        from .stretched_string import StringTreadParameters
        from .tread_simulate import torque_first_harmonic

        tread = StringTreadParameters(**p.as_dict(), sigma=0.02, k_tread=5e5)
        tread.simulate(V, l, 0.05, psi0=0.05)  # forces, advance, run; torque_one
        tread.characteristic(np.array([1.0 + 30j]), V, l)  # tread_modes
        tread.characteristic_derivatives(np.array([1.0 + 30j]), V, l)  # torque_slopes
        tread.polish_roots(np.array([1.0 + 30j]), V, l)  # newton_roots
        torque_first_harmonic(tread, V, l, 40.0, 0.01, 32, periods=1)
        psi = 0.01 * np.sin(2 * np.pi * np.arange(24) / 24)
        tread.periodic_torque_derivatives(V, l, psi, T)  # periodic_pass, linearise
    if "chart" in groups:
        linear.spectral_data(p, V, [0.1, 0.15], [20, 20], method="fast")  # step blocks, dominant root
        linear.semi_discretised_boundary(p, 0.5, 20.0, l, 20)  # the characteristic value
    return time.perf_counter() - t0


if __name__ == "__main__":  # pragma: no cover - `make setup`
    print(f"numba kernels compiled (or found in the cache) in {compile_kernels():.1f} s")
