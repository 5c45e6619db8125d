"""Benchmark: how the collocation's pieces converge as the mesh is refined (issue: multipliers
you can trust on non-smooth orbits).

1. The contact torque on a prescribed smooth yaw history ψ(t) = r sin(2πt/T) (no orbit, no
   Newton): its largest error over the period against a mesh 4x finer than the finest, on
   meshes of N = 30..960 points, and the order fitted to it; small amplitudes (a thin sliding
   zone at the rear edge) and large ones (sliding over much of the patch), on paper-damped,
   on paper-undamped next to l = a, where the trivial multiplier is worst, and with a = 0.07 m.
2. What the variational equation sees: the derivative of that torque with respect to the
   history's phase (ψ(t) = r sin(2πt/T + φ), central differences in φ), the same cases, with
   and without sliding: first order where a sliding zone retreats within the period (the
   kinks it leaves in the patch sweep across the tips with φ), second order without sliding.
3. The Floquet multipliers of limit cycles solved on meshes of 40, 80 and 160 intervals
   (degree 3), with the variational equation plain and averaged over the tips' entry phase
   (`[floquet] phases`): the trivial multiplier's distance from 1 and the leading one, μ_max,
   at points of one section of paper-damped (l = 0.15 m) and one of paper-undamped (l = 0.055
   m, the lobes next to l = a).
4. The Floquet stage on whole sections, plain (phases 1, refined where the verdict is at
   stake) and with its defaults (8 phases, up to 32, refined wherever the error is above 1e-3):
   `make study`'s sections of both paper configs and the a = 0.07 m undamped caster at
   l = 0.08, 0.09, 0.11 m (V 0.12-1.6 m/s), and two sections of paper-undamped's low-speed lobes
   (l = 0.065, 0.08 m, V 0.12-1.2 m/s): the share of points whose trivial multiplier is
   within 1e-3 of 1, the worst, the verdicts that change, the stage's time (2 cores).

Run with `make benchmark`; results go to benchmarks/results/multiplier_order.json (and stdout).
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
from results_io import write_result

from shimmy_cli.analysis import branches as cont
from shimmy_cli.config import continuation_settings, floquet_settings, hopf_settings, load_config
from shimmy_cli.model import contact
from shimmy_cli.model.orbit import OrbitProblem
from shimmy_cli.numerics.collocation import PeriodicMesh
from shimmy_cli.reports import NEAR_FOLD
from shimmy_cli.stages.floquet import compute_floquet, orbit_multipliers, refined_orbit

ROOT = Path(__file__).resolve().parents[1]
MESHES = (30, 60, 120, 240, 480, 960)
TORQUE_CASES = (  # config, contact half-length a [m] (None: the config's), V [m/s], l [m], T [s], r [rad]
    ("paper-damped", None, 0.7, 0.15, 0.15, 1e-4),
    ("paper-damped", None, 0.7, 0.15, 0.15, 0.01),
    ("paper-damped", None, 0.7, 0.15, 0.15, 0.03),
    ("paper-undamped", None, 0.25, 0.055, 0.2, 0.002),
    ("paper-undamped", None, 0.25, 0.055, 0.2, 0.02),
    ("paper-damped", 0.07, 0.3, 0.15, 0.2, 0.002),
    ("paper-damped", 0.07, 0.3, 0.08, 0.2, 0.002),  # l close to a: a thin rear sliding zone
    ("paper-damped", 0.07, 0.3, 0.08, 0.2, 0.02),
)
INTERVALS = (40, 80, 160)
PHASES = (1, 8)  # the plain variational equation, and the Floquet stage's default average
STAGE_PHASES = ((1, 1, "stake"), (8, 32, "all"))  # (phases, max_phases, refine): plain, and the stage's defaults
STUDY_SECTIONS = (  # config, contact half-length a [m] (None: the config's), caster lengths [m], V window [m/s]
    ("paper-damped", None, (0.1, 0.15, 0.2, 0.25, 0.3), (0.3, 1.6)),
    ("paper-undamped", None, (0.15, 0.25), (0.3, 1.6)),
    ("paper-undamped", 0.07, (0.08, 0.09, 0.11), (0.12, 1.6)),
    ("paper-undamped", None, (0.065, 0.08), (0.12, 1.2)),  # two sections of the low-speed lobes (make figures)
)


def fitted_order(N, err) -> float:
    """-slope of log(err) against log(N), least squares."""
    return float(-np.polyfit(np.log(N), np.log(err), 1)[0])


def torque_convergence(p, V, l, T, r):
    def torque(n):
        t = np.arange(n) / n
        return contact.periodic_integrals(p, V, l, r * np.sin(2 * np.pi * t), T)[0]

    ref_n = 4 * MESHES[-1]
    ref = torque(ref_n)
    errors = [float(np.max(np.abs(torque(n) - ref[:: ref_n // n])) / np.max(np.abs(ref))) for n in MESHES]
    return errors, fitted_order(MESHES, errors)


def phase_derivative_convergence(p, V, l, T, r, sliding, eps=1e-6):
    """Largest error of dM/dφ over the period (relative) on MESHES against 4x the finest, and its order."""

    def derivative(n):
        t = np.arange(n) / n
        up = contact.periodic_integrals(p, V, l, r * np.sin(2 * np.pi * t + eps), T, sliding=sliding)[0]
        down = contact.periodic_integrals(p, V, l, r * np.sin(2 * np.pi * t - eps), T, sliding=sliding)[0]
        return (up - down) / (2 * eps)

    ref_n = 4 * MESHES[-1]
    ref = derivative(ref_n)
    errors = [float(np.max(np.abs(derivative(n) - ref[:: ref_n // n])) / np.max(np.abs(ref))) for n in MESHES]
    return errors, fitted_order(MESHES, errors)


def section_points(config, l, v_window, picks):
    """(V, problem, u) at `picks` points spread over the branches of one section."""
    cfg = load_config(ROOT / "configs" / f"{config}.toml")
    p = cfg.model
    s = continuation_settings(cfg, v_min=v_window[0], v_max=v_window[1], caster_lengths=(l,), max_points=400)
    rows, frames = cont.continue_section(cont.SectionTask(p, l, tuple(cont.hopf_points_at(p, l, None, s, hopf_settings(cfg))), s))
    b, o = pd.DataFrame(rows, columns=cont.BRANCH_COLUMNS), pd.concat(frames, ignore_index=True)
    inner = b[b["kind"] == "regular"].reset_index(drop=True)
    chosen = inner.iloc[np.linspace(0, len(inner) - 1, picks).round().astype(int)]
    problem = OrbitProblem(p, l, PeriodicMesh(s.intervals, s.degree))
    out = []
    for r in chosen.itertuples():
        oo = o[(o["branch_id"] == r.branch_id) & (o["point"] == r.point)]
        u = problem.vector(dict(psi=oo["psi"].to_numpy(), Omega=oo["Omega"].to_numpy()), r.T)
        out.append((float(r.V), float(r.psi_max), problem, u))
    return out


def multiplier_convergence(config, l, v_window, phases, picks=6):
    rows = []
    for V, amp, problem, u in section_points(config, l, v_window, picks):
        trivial, mu, seconds = [], [], []
        for n in INTERVALS:
            t0 = time.perf_counter()
            pr, uu = (problem, u) if n == problem.mesh.intervals else refined_orbit(problem, u, V, n) or (None, None)
            if pr is None:
                trivial.append(None), mu.append(None), seconds.append(None)
                continue
            m = orbit_multipliers(pr, uu, V, phases)
            trivial.append(float(m.trivial_error)), mu.append(float(m.mu_max)), seconds.append(round(time.perf_counter() - t0, 3))
        ok = [e for e in trivial if e]
        order = fitted_order(INTERVALS[: len(ok)], ok) if len(ok) == len(INTERVALS) else None
        rows.append(dict(V=V, psi_max=amp, trivial_error=trivial, mu_max=mu, seconds=seconds, trivial_order=order))
    return rows


def study_sections(config, a, lengths, v_window):
    """The Floquet stage on the sections (continued once), with each of PHASES."""
    cfg = load_config(ROOT / "configs" / f"{config}.toml")
    p = cfg.model if a is None else replace(cfg.model, a=a)
    s = continuation_settings(cfg, v_min=v_window[0], v_max=v_window[1], caster_lengths=lengths, max_points=400)
    rows, frames = [], []
    for l in lengths:
        r, f = cont.continue_section(cont.SectionTask(p, l, tuple(cont.hopf_points_at(p, l, None, s, hopf_settings(cfg))), s))
        rows += r
        frames += f
    branches, orbits = pd.DataFrame(rows, columns=cont.BRANCH_COLUMNS), pd.concat(frames, ignore_index=True)
    out, tables = dict(config=config, a=p.a, caster_lengths=list(lengths), v_window=list(v_window), points=len(branches)), {}
    for phases, max_phases, refine in STAGE_PHASES:
        t0 = time.perf_counter()
        fs = floquet_settings(cfg, phases=phases, max_phases=max_phases, refine=refine)
        table = compute_floquet(p, branches, orbits, s.intervals, s.degree, settings=fs)
        e = table["trivial_error"].to_numpy()
        tables[phases] = table
        out[f"phases_{phases}"] = dict(
            within_1e3=round(float(np.mean(e <= 1e-3)), 4),
            above_1e3=int(np.sum(~(e <= 1e-3))),
            worst=float(np.nanmax(e)),
            median=float(np.nanmedian(e)),
            refined=int(np.sum(table["intervals"] > s.intervals)),
            seconds=round(time.perf_counter() - t0, 2),
        )
    plain, averaged = tables[STAGE_PHASES[0][0]], tables[STAGE_PHASES[-1][0]]
    changed = plain["stable"] != averaged["stable"]
    out["verdict_changes"] = int(changed.sum())
    kinds = branches.set_index(["l", "branch_id", "point"])["kind"]
    out["verdict_changes_at"] = [
        dict(l=float(r.l), branch_id=int(r.branch_id), point=int(r.point), kind=str(kinds[(r.l, r.branch_id, r.point)]))
        for r in averaged[changed].itertuples()
    ]
    out["mu_max_shift_max"] = float(np.nanmax(np.abs(plain["mu_max"] - averaged["mu_max"])))
    off = ~(averaged["trivial_error"] <= 1e-3)  # with the defaults: what the points still off share
    out["contact"] = {k: int(v) for k, v in averaged["contact"].value_counts().items()}
    out["off_by_contact"] = {k: int(v) for k, v in averaged[off]["contact"].value_counts().items()}
    out["off_next_to_fold"] = int((off & (np.abs(averaged["mu_max"] - 1) < NEAR_FOLD)).sum())
    return out


def main():
    torque = []
    for config, a, V, l, T, r in TORQUE_CASES:
        p = load_config(ROOT / "configs" / f"{config}.toml").model
        p = p if a is None else replace(p, a=a)
        errors, order = torque_convergence(p, V, l, T, r)
        steps = [round(float(v), 2) for v in -np.diff(np.log2(errors))]
        derivative = {}
        for sliding in (True, False):
            d_errors, d_order = phase_derivative_convergence(p, V, l, T, r, sliding)
            derivative["sliding" if sliding else "linear"] = dict(rel_errors=d_errors, order=round(d_order, 2))
        torque.append(
            dict(
                config=config,
                a=p.a,
                V=V,
                l=l,
                T=T,
                r=r,
                N=list(MESHES),
                rel_errors=errors,
                order=round(order, 2),
                step_orders=steps,
                phase_derivative=derivative,
            )
        )
    sections = [
        dict(config=c, l=l, phases=ph, points=multiplier_convergence(c, l, w, ph))
        for c, l, w in (("paper-damped", 0.15, (0.3, 1.6)), ("paper-undamped", 0.055, (0.12, 0.45)))
        for ph in PHASES
    ]
    for s in sections:
        orders = [r["trivial_order"] for r in s["points"] if r["trivial_order"] is not None]
        s["median_trivial_order"] = round(float(np.median(orders)), 2) if orders else None
        s["worst_trivial_error_160"] = max((r["trivial_error"][-1] or 0.0) for r in s["points"])
    studies = [study_sections(*case) for case in STUDY_SECTIONS]
    write_result("multiplier_order", dict(intervals=list(INTERVALS), degree=3, torque=torque, sections=sections, studies=studies))


if __name__ == "__main__":
    main()
