"""The non-smooth Hopf coefficient δ and its cone, judged by the simulator."""

import numpy as np
import pytest
from typer.testing import CliRunner

from shimmy_cli import store
from shimmy_cli.cli import app
from shimmy_cli.config import hopf_settings
from shimmy_cli.model import brush_linear, hopf, linear
from shimmy_cli.model import simulate as sim
from shimmy_cli.model.parameters import ModelParameters
from shimmy_cli.stages import hopf as hopf_stage


def boundary(p, l, index):
    return linear.exact_boundaries(p, l, 0.1, 3.0)[index]


@pytest.mark.parametrize("cfg, l, index", [("damped", 0.15, 0), ("damped", 0.25, -1), ("undamped", 0.2, -2)])
def test_delta_does_not_depend_on_the_small_amplitude_or_the_mesh(cfg, l, index, request):
    p = request.getfixturevalue(cfg).model
    V, w = boundary(p, l, index)
    n = hopf.harmonic_mesh(p, V, w)
    ref = hopf.hopf_coefficient(p, V, l, w, amplitude=1e-4, n=n)
    assert abs(ref) > 5.0
    for r, m in ((2e-5, n), (3e-4, n), (1e-4, 2 * n), (1e-4, n + 7)):
        assert hopf.hopf_coefficient(p, V, l, w, amplitude=r, n=m) == pytest.approx(ref, rel=0.02)


def test_delta_vanishes_at_the_neutral_line_l_equals_a(undamped):
    p = undamped.model
    deltas = []
    for eps in (0.02, 0.01, 0.005, 0.0025):
        V, w = boundary(p, p.a + eps, -1)  # the highest-speed boundary, which reaches l = a
        deltas.append(abs(hopf.hopf_coefficient(p, V, p.a + eps, w)))
    assert np.all(np.diff(deltas) < 0)
    assert deltas[-1] < 0.25 * deltas[0]  # roughly linear in l - a
    # on the line itself (every V is neutral there) δ is zero
    w_a = np.sqrt(p.k * brush_linear.second_moment(p, p.a) / p.inertia(p.a))
    assert abs(hopf.hopf_coefficient(p, 0.7, p.a, w_a)) < 1e-3 * deltas[0]


def test_undamped_boundaries_alternate_sub_and_supercritical(undamped):
    p, l = undamped.model, 0.2
    kinds = []
    for V, w in linear.exact_boundaries(p, l, 0.25, 3.0):
        kinds.append(hopf_stage.hopf_point(p, l, V, w, hopf_settings())["criticality"])
    assert len(kinds) >= 6
    assert all(a != b for a, b in zip(kinds, kinds[1:], strict=False)), kinds
    assert set(kinds) == {"sub", "super"}


def test_cone_matches_the_simulated_stable_cycle_near_a_supercritical_boundary(damped):
    p, l = damped.model, 0.15
    Vc, w = boundary(p, l, 1)  # 0.834 m/s, regains stability as V grows
    point = hopf_stage.hopf_point(p, l, Vc, w, hopf_settings())
    assert point["criticality"] == "super" and point["cone_slope"] < 0  # cycles below V_cr
    for dv, tol in ((0.005, 0.05), (0.01, 0.1)):
        V = Vc - dv
        r0 = point["cone_slope"] * (V - Vc)
        # half the default step: the default (40 tips per patch) makes the cycle ~10 % small here
        run = sim.simulate(p, V, l, 60.0, dt=sim.default_time_step(p, V, l) / 2, psi0=1.5 * r0)
        assert sim.classify(run.t, run.psi, r0) == "cycle"
        assert sim.late_amplitude(run.t, run.psi) == pytest.approx(r0, rel=tol)


@pytest.mark.parametrize("l", [0.15, 0.2])
def test_first_destabilising_boundary_of_damped_is_subcritical_and_bistable(damped, l):
    """The lowest speed where the straight line loses stability at large caster length: δ > 0,
    and just below it the simulator shows bistability (small kick dies, large kick shimmies)."""
    p = damped.model
    crossings = [(V, w) for V, w in linear.exact_boundaries(p, l, 0.3, 3.0) if linear.speed_sensitivity(p, 1j * w, V, l).real > 0]
    Vc, w = crossings[0]
    point = hopf_stage.hopf_point(p, l, Vc, w, hopf_settings())
    assert point["criticality"] == "sub"
    V = Vc - 0.02
    small = sim.simulate(p, V, l, 40.0, psi0=0.001)
    large = sim.simulate(p, V, l, 40.0, psi0=0.05)
    assert sim.classify(small.t, small.psi, 0.001) == "rest"
    assert sim.classify(large.t, large.psi, 0.05) == "cycle"


def test_hopf_stage_reads_the_chart_and_writes_its_table(tmp_path, damped):
    out = tmp_path / "out"
    args = ["--config", str(damped.path), "--out", str(out), "--quiet"]
    grid = ["--v-min", "0.4", "--v-max", "1.2", "--n-v", "40", "--l-min", "0.15", "--l-max", "0.3", "--n-l", "3"]
    assert CliRunner().invoke(app, ["chart", *args, *grid]).exit_code == 0
    result = CliRunner().invoke(app, ["hopf", *args])
    assert result.exit_code == 0, result.output
    table, meta = store.read_table(out / "hopf.parquet")
    boundaries, _ = store.read_table(out / "boundaries.parquet")
    assert list(table.columns) == hopf_stage.COLUMNS and len(table) == len(boundaries)
    assert meta["stage"] == "hopf" and meta["settings"]["chart_settings"]["n_v"] == 40
    assert set(table["criticality"]) <= {"sub", "super", "neutral"}
    cycles_side = np.sign(table["cone_slope"])
    assert np.all(cycles_side == -np.sign(table["dmu_dV"] * table["delta"]))
    assert (out / "hopf.png").stat().st_size > 0


def test_hopf_without_chart_computes_it_first(tmp_path, damped):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(
        damped.path.read_text()
        .replace("n_v = 200", "n_v = 20")
        .replace("n_l = 150", "n_l = 3")
        .replace("l_min = 0.0", "l_min = 0.15")
    )
    result = CliRunner().invoke(app, ["hopf", "--config", str(cfg), "--out", str(tmp_path / "o"), "--quiet"])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "o" / "boundaries.parquet").is_file() and (tmp_path / "o" / "hopf.parquet").is_file()


def test_hopf_bad_amplitude(damped):
    result = CliRunner().invoke(app, ["hopf", "--config", str(damped.path), "--amplitude", "0.5"])
    assert result.exit_code == 2 and "--amplitude 0.5 must be below 0.01" in result.output


def test_delta_is_the_rear_edges_sliding_zone_in_closed_form():
    """The brush's δ (first harmonic of the sliding tips minus the same without sliding) against
    its small-amplitude limit written from the rear edge alone: a bristle there carries the
    linear force F = k ((a + l) + (a - l) e^{-2aiω/V}) per unit ψ, the zone |f|/(μ p') wide
    (p' = 3 F_z/(2a²)) takes D = f |f| / (2 μ p') off the edge, first harmonic
    D̂ = 4 r² |F| F / (3π μ p'), torque (a + l) D̂. The tips' δ tends to it linearly in r (the
    next order), on a caster that is not the paper's."""
    p = ModelParameters(mass=4.0, J_C=0.12, lC_over_l=0.8, k=200000.0, Fz=60.0, mu=0.9, a=0.06, b_t=0.3)
    l = 0.15
    for V, w in linear.exact_boundaries(p, l, 0.1, 3.0)[:2]:
        a, c = p.a, 1j * w / V
        F = p.k * ((l + a) + (a - l) * np.exp(-2 * a * c))
        D = 4 * abs(F) * F / (3 * np.pi * p.mu * 3 * p.Fz / (2 * a**2))
        d_lam, _ = linear.characteristic_derivatives(p, 1j * w, V, l)
        closed = ((a + l) * D / d_lam).real
        tips = [hopf.hopf_coefficient(p, V, l, w, amplitude=r) for r in (1e-4, 1e-5)]
        assert abs(tips[0] / closed - 1) < 0.015 and abs(tips[1] / closed - 1) < 0.002
