"""The stretched string as a carcass with a brush tread (`model.tread_linear`, config key
k_tread): its closed-form characteristic function against the model's integral equation solved
by quadrature, its two limits (a rigid tread: the glued string; no relaxation: the brush with
the series stiffness), and the chart from the exact D against a direct root search."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from shimmy_cli.config import ChartSettings, parse_model
from shimmy_cli.model import linear
from shimmy_cli.model.parameters import ModelParameters
from shimmy_cli.model.stretched_string import StretchedStringParameters, StringTreadParameters
from shimmy_cli.stages.chart import compute_chart

# a caster that is not the paper's: longer patch, lighter damping, another load
BRUSH = ModelParameters(mass=4.0, J_C=0.12, lC_over_l=0.8, k=200000.0, Fz=60.0, mu=0.9, a=0.06, b_t=0.3)
TREAD = StringTreadParameters(**BRUSH.as_dict(), sigma=0.03, k_tread=5.0e5)
LAMBDAS = np.array([0.5 + 25j, -1.0 + 60j, 2.0 + 140j, 15.0 + 0j, -3.0 + 8j])


def _nystrom_torque(p, lam, V, l, n=3001):
    """M per unit ψ of the mode e^{λt} from the model's integral equation on the patch: the
    carcass v = (1/k) ∫ g(x - x') f(x') dx' with the infinite string's kernel g = e^{-|x|/σ}/(2σ),
    the tread's force f = k_t (y - v), the tip y = (l - x) + U e^{-λ (a - x)/V}, the entry
    U = (a - l) + v(a); trapezoid nodes (the kernel's kink on the nodes), M = ∫ (x - l) f dx."""
    a, s, kt, k = p.a, p.sigma, p.k_tread, p.k
    x = np.linspace(a, -a, n)
    w = np.full(n, x[0] - x[1])
    w[[0, -1]] /= 2
    G = np.exp(-np.abs(x[:, None] - x[None, :]) / s) / (2 * s) * w[None, :] / k  # v = G f
    e = np.exp(-lam * (a - x) / V)
    # unknowns f (n) and U: f = kt (y - G f), U - (G f)[0] = a - l
    A = np.zeros((n + 1, n + 1), dtype=complex)
    A[:n, :n] = np.eye(n) + kt * G
    A[:n, n] = -kt * e
    A[n, :n] = -G[0]
    A[n, n] = 1.0
    rhs = np.concatenate([kt * (l - x), [a - l]]).astype(complex)
    f = np.linalg.solve(A, rhs)[:n]
    return np.sum(w * (x - l) * f)


@pytest.mark.parametrize("l", [0.03, 0.15])
def test_the_closed_form_is_the_integral_equation_of_the_model(l):
    """J λ² + b_t λ - D(λ) equals the torque of the integral equation solved by quadrature (a
    route through the infinite string's Green's function, not the patch's ODE)."""
    V = 0.9
    closed = TREAD.inertia(l) * LAMBDAS**2 + TREAD.b_t * LAMBDAS - TREAD.characteristic(LAMBDAS, V, l)
    # trapezoid nodes converge at second order: Richardson's extrapolation from 600 and 1200 intervals
    coarse, fine = (np.array([_nystrom_torque(TREAD, lam, V, l, n) for lam in LAMBDAS]) for n in (601, 1201))
    quadrature = (4 * fine - coarse) / 3
    assert np.max(np.abs(closed - quadrature) / np.abs(closed)) < 1e-6


def test_a_rigid_tread_is_the_glued_string_and_no_relaxation_the_series_brush():
    V, l = 0.9, 0.1
    glued = StretchedStringParameters(**BRUSH.as_dict(), sigma=0.03)
    D_s = glued.characteristic(LAMBDAS, V, l) / (1 + glued.sigma * LAMBDAS / V)
    gaps = []
    for kt in (1e8, 1e10, 1e12):
        rigid = dataclasses.replace(TREAD, k_tread=kt)
        gaps.append(np.max(np.abs(rigid.characteristic(LAMBDAS, V, l) / D_s - 1)))
    assert gaps[-1] < 2e-3 and gaps[0] / gaps[1] > 8 and gaps[1] / gaps[2] > 8  # → 0 as k_t^(-1/2)
    for sigma in (1e-4, 1e-6):
        short = dataclasses.replace(TREAD, sigma=sigma)
        series = dataclasses.replace(BRUSH, k=BRUSH.k * TREAD.k_tread / (BRUSH.k + TREAD.k_tread))
        gap = np.max(np.abs(short.characteristic(LAMBDAS, V, l) / series.characteristic(LAMBDAS, V, l) - 1))
        assert gap < 30 * sigma
    # the steady side force per slip angle: the glued string's 2 k (a + σ)² and the series brush's
    assert dataclasses.replace(TREAD, k_tread=1e12).cornering_stiffness == pytest.approx(2 * BRUSH.k * 0.09**2, rel=1e-3)
    series_k = BRUSH.k * TREAD.k_tread / (BRUSH.k + TREAD.k_tread)
    assert dataclasses.replace(TREAD, sigma=1e-6).cornering_stiffness == pytest.approx(2 * series_k * 0.06**2, rel=1e-4)


def test_derivatives_are_those_of_the_function():
    V, l, lam, h = 0.9, 0.1, 0.7 + 33j, 1e-5
    d_lam, d_V = TREAD.characteristic_derivatives(lam, V, l)
    fd_lam = (TREAD.characteristic(lam + h, V, l) - TREAD.characteristic(lam - h, V, l)) / (2 * h)
    fd_V = (TREAD.characteristic(lam, V + h, l) - TREAD.characteristic(lam, V - h, l)) / (2 * h)
    assert abs(d_lam / fd_lam - 1) < 1e-7 and abs(d_V / fd_V - 1) < 1e-7


def test_a_config_with_k_tread_builds_the_tread_model():
    table = dict(tyre="stretched_string", **BRUSH.as_dict(), sigma=0.03)
    assert type(parse_model(table)) is StretchedStringParameters
    assert type(parse_model({**table, "k_tread": 5e5})) is StringTreadParameters
    with pytest.raises(Exception, match="k_tread"):
        parse_model({**table, "k_tread": -1.0})


def test_the_exact_chart_agrees_with_the_argument_principle():
    """The chart of the tread (no state-space form: the count at the lowest speed changed at each
    exact crossing, the rightmost root by Newton) against the argument principle at every grid
    point: no root of D right of the reported growth rate (the winding of D round the
    half-plane beyond it, up to the frequency bound), the reported exponent a root of D, and the
    count of roots with Re λ > 0 zero exactly where the point is stable."""
    from shimmy_cli.numerics.roots import zeros_inside

    s = ChartSettings(v_min=0.2, v_max=2.0, n_v=10, l_min=0.02, l_max=0.3, n_l=5)
    chart, boundaries = compute_chart(TREAD, s)
    assert not boundaries.empty and chart["exact"].all() and 0 < chart["stable"].mean() < 1
    for row in chart.itertuples():
        R = 1.05 * TREAD.frequency_bound(row.l)

        def D(lam, row=row):
            return TREAD.characteristic(lam, row.V, row.l)

        def beyond(x, R=R):  # the rectangle x ≤ Re λ ≤ R, |Im λ| ≤ R, counter-clockwise
            return [x - 1j * R, R - 1j * R, R + 1j * R, x + 1j * R]

        assert zeros_inside(D, beyond(row.growth_rate + 1e-4), 256) == 0, (row.V, row.l)
        assert abs(D(complex(row.growth_rate, row.frequency))) < 1e-8 * TREAD.k * TREAD.a**3
        assert row.stable == (zeros_inside(D, beyond(0.0), 256) == 0), (row.V, row.l)
    for b in boundaries.itertuples():
        assert abs(TREAD.characteristic(1j * b.omega, b.V, b.l)) < 1e-8 * TREAD.k * TREAD.a**3


def _crossings(p, l):
    return linear.exact_boundaries(p, l, 0.2, 3.0)


@pytest.mark.parametrize("sigma, k_tread, l, tol", [(0.03, 5.0e5, 0.15, 0.005), (0.015, 3.0e5, 0.2, 0.03)])
def test_delta_is_the_small_amplitude_limit_of_the_sliding_tips(sigma, k_tread, l, tol):
    """δ from the rear edge's sliding zone (leading order in r) against the torque's first
    harmonic of the sliding contact itself (`tread_simulate.torque_first_harmonic`: tips with
    their active set, ψ = r cos ωt prescribed), minus the same tips without sliding, at two
    amplitudes: its excess over r² is linear in r, extrapolated to r = 0. The amplitudes keep
    the sliding zone (about 2e-3 m at 1e-3 rad here) well inside the inner length σ/√(1 + κ)
    over which the tread beside it takes up its force; the second caster's zone spans 8 tips
    only (hence 3 %)."""
    from shimmy_cli.model.hopf import hopf_coefficient
    from shimmy_cli.model.tread_simulate import torque_first_harmonic

    p = dataclasses.replace(TREAD, sigma=sigma, k_tread=k_tread)
    V, w = _crossings(p, l)[0]
    d_lam, _ = p.characteristic_derivatives(1j * w, V, l)
    tips = []
    for r in (2e-3, 1e-3):
        excess = torque_first_harmonic(p, V, l, w, r, 512) - torque_first_harmonic(p, V, l, w, r, 512, sliding=False)
        tips.append((excess / (r**2 * d_lam)).real)
    assert hopf_coefficient(p, V, l, w) == pytest.approx(2 * tips[1] - tips[0], rel=tol)


def _peaks(run, period):
    k = (run.t / period).astype(int)
    out = np.zeros(k.max() + 1)
    np.maximum.at(out, k, np.abs(run.psi))
    return out[:-1]


def test_small_motions_of_the_simulator_grow_at_the_rate_of_the_rightmost_root():
    """A kick of 1e-6 rad (a sliding zone far below the tips' spacing: linear) on both sides of
    a boundary: the growth of the peaks per period equals e^{Re λ T} of the exact rightmost root."""
    l = 0.15
    V_cr, _ = _crossings(TREAD, l)[0]
    for V in (0.95 * V_cr, 1.05 * V_cr):
        lam = linear.characteristic_roots(TREAD, V, l)[0]
        T = 2 * np.pi / lam.imag
        run = TREAD.simulate(V, l, 30 * T, psi0=1e-6)
        peaks = _peaks(run, T)
        rate = np.polyfit(np.arange(10, peaks.size), np.log(peaks[10:]), 1)[0] / T
        assert rate == pytest.approx(lam.real, abs=0.03 * abs(lam.real) + 0.01)


def test_the_simulator_confirms_the_criticality_on_both_boundaries():
    """Where δ < 0 (supercritical) a kick on the unstable side settles on a small cycle of the
    cone's order, from above as from below; where δ > 0 (subcritical), on the stable side, a
    kick below the cone's unstable cycle decays and one above it grows to a large cycle."""
    from shimmy_cli.model.hopf import hopf_quantities
    from shimmy_cli.model.simulate import late_amplitude

    def _run(run):
        return run.t, run.psi

    l = 0.15
    (V_sub, w_sub), (V_super, w_super) = _crossings(TREAD, l)
    _, delta_super, cone_super = hopf_quantities(TREAD, V_super, l, w_super)
    _, delta_sub, cone_sub = hopf_quantities(TREAD, V_sub, l, w_sub)
    assert delta_super < 0 < delta_sub
    V = 0.96 * V_super
    r0 = cone_super * (V - V_super)
    # kicks a factor 4 apart, half and twice the cone's amplitude, end within 30 % of each other
    late = [late_amplitude(*_run(TREAD.simulate(V, l, 12.0, psi0=kick))) for kick in (0.5 * r0, 2 * r0)]
    assert 0.5 * r0 < min(late) and max(late) < 2 * r0 and max(late) / min(late) < 1.3
    # below the subcritical point the unstable cycle of the cone separates decay from growth
    V = 0.98 * V_sub
    r0 = cone_sub * (V - V_sub)
    assert late_amplitude(*_run(TREAD.simulate(V, l, 8.0, psi0=0.5 * r0))) < 0.5 * r0
    assert late_amplitude(*_run(TREAD.simulate(V, l, 8.0, psi0=2 * r0))) > 4 * r0


def test_the_tread_config_runs_through_the_commands(tmp_path):
    """configs/paper-damped-tread.toml: chart, hopf (δ known, both criticalities at l = 0.15 m),
    simulate, and continue, floquet and label on one section."""
    from typer.testing import CliRunner

    from shimmy_cli import store
    from shimmy_cli.cli import app

    root = Path(__file__).resolve().parents[1]
    config, out = str(root / "configs" / "paper-damped-tread.toml"), tmp_path / "out"

    def cli(*args):
        return CliRunner().invoke(app, list(args))

    grid = ["--v-min", "0.5", "--v-max", "1.2", "--n-v", "8", "--l-min", "0.13", "--l-max", "0.2", "--n-l", "3"]
    res = cli("chart", "--config", config, "--out", str(out), "--quiet", *grid)
    assert res.exit_code == 0, res.output
    res = cli("hopf", "--config", config, "--out", str(out), "--quiet")
    assert res.exit_code == 0, res.output
    hopf, _ = store.read_table(out / "hopf.parquet")
    assert set(hopf["criticality"]) == {"sub", "super"} and np.isfinite(hopf["delta"]).all()
    sim = tmp_path / "sim.parquet"
    res = cli(
        "simulate",
        "--config",
        config,
        "--speed",
        "0.8",
        "--caster-length",
        "0.2",
        "--psi0",
        "0.01",
        "--t-end",
        "2",
        "--out",
        str(sim),
        "--quiet",
    )
    assert res.exit_code == 0 and sim.exists(), res.output
    # the periodic-orbit stages: the branch from the supercritical crossing near 0.87 m/s, on a
    # coarse mesh; its cycles are stable (Floquet) and a simulated point agrees
    section = tmp_path / "section.toml"
    window = "\n[continuation]\ncaster_lengths = [0.15]\nv_min = 0.8\nv_max = 1.0\nintervals = 16\n"
    section.write_text(Path(config).read_text() + window)
    res = cli("label", "--config", str(section), "--out", str(tmp_path / "label"), "--quiet")
    assert res.exit_code == 0, res.output
    labels, _ = store.read_table(tmp_path / "label" / "labels.parquet")
    floquet, _ = store.read_table(tmp_path / "label" / "floquet.parquet")
    assert len(labels) >= 5 and labels["stable"].all() and (floquet["mu_max"] < 1).all()
    simulated = labels["stable_simulation"].dropna()
    assert len(simulated) >= 1 and simulated.astype(bool).all()
