"""Floquet multipliers against exact oracles and against the simulator."""

import numpy as np
import pandas as pd
import pytest
from scipy.special import lambertw

from shimmy_cli.analysis import branches as cstage
from shimmy_cli.config import continuation_settings, floquet_settings, hopf_settings
from shimmy_cli.errors import ShimmyInputError
from shimmy_cli.executor import SERIAL, Executor
from shimmy_cli.model import linear
from shimmy_cli.model import simulate as sim
from shimmy_cli.model.orbit import OrbitProblem
from shimmy_cli.numerics import floquet as fq
from shimmy_cli.numerics.collocation import PeriodicMesh
from shimmy_cli.numerics.floquet import monodromy, multipliers
from shimmy_cli.stages import floquet as fstage


def leading(values, k):
    return values[np.argsort(-np.abs(values))][:k]


def assert_matches(computed, exact, tol):
    """Every exact multiplier has a computed one within tol (relative to its modulus)."""
    for mu in exact:
        assert np.min(np.abs(computed - mu)) < tol * max(abs(mu), 0.05), (mu, computed[:8])


@pytest.mark.parametrize("delay_over_period", [0.4, 2.5, 12.0])
def test_delay_equation_multipliers_are_exp_of_the_lambert_w_roots(delay_over_period):
    """x' = -x(t - τ): roots λ = W_k(-τ)/τ; on an orbit of any period T, μ = exp(λ T)."""
    mesh = PeriodicMesh(20, 4)
    N, T = mesh.size, 1.3
    K = int(round(delay_over_period * N))
    tau = K * T / N
    B = np.zeros((N, K + 1, 1, 1))
    B[:, K, 0, 0] = -1.0
    mu = multipliers(monodromy(mesh, T, B), trivial=False).values
    roots = [lambertw(-tau, k) / tau for k in (0, -1, 1, 2, -2)]
    assert_matches(mu, leading(np.exp(np.array(roots) * T), 3), 1e-5)


@pytest.mark.parametrize("speed, caster_length", [(0.7, 0.15), (0.3, 0.2)])
@pytest.mark.parametrize("period_over_delay", [0.5, 2.0])
@pytest.mark.parametrize("mesh, tol", [((40, 3), 2e-2), ((80, 3), 5e-3)])
def test_rectilinear_motion_as_an_orbit_has_the_multipliers_exp_lambda_T(
    damped, speed, caster_length, period_over_delay, mesh, tol
):
    """ψ ≡ 0 taken as a periodic orbit of arbitrary period T (below and above τ = 2a/V): its
    multipliers are exp(λ_k T), λ_k the roots of the closed-form D (found independently).
    The default mesh is within 2 %, twice as many points within 0.5 % (the worst case is the
    long period at low speed)."""
    p = damped.model
    T = period_over_delay * 2 * p.a / speed
    problem = OrbitProblem(p, caster_length, PeriodicMesh(*mesh))
    u = np.zeros(2 * problem.N + 1)
    u[-1] = T
    mu = multipliers(monodromy(problem.mesh, T, problem.variational_blocks(u, speed)), trivial=False).values
    roots = np.array(linear.characteristic_roots(p, speed, caster_length))
    exact = np.exp(np.concatenate([roots, roots.conj()]) * T)
    assert_matches(mu, leading(exact, 4), tol)


def test_leading_multipliers_of_a_large_monodromy_by_arnoldi_equal_the_dense_ones(damped, monkeypatch):
    """Rectilinear motion at 0.12 m/s as an orbit of a sixth of the delay: a monodromy of more
    than DENSE_MAX rows, whose leading multipliers (ARPACK) are the dense eigenvalues'."""
    p, V = damped.model, 0.12
    problem = OrbitProblem(p, 0.25, PeriodicMesh(40, 3))
    u = np.zeros(2 * problem.N + 1)
    u[-1] = 2 * p.a / V / 6
    M = monodromy(problem.mesh, u[-1], problem.variational_blocks(u, V))
    assert M.shape[0] > fq.DENSE_MAX
    arnoldi = multipliers(M, trivial=False).values
    monkeypatch.setattr(fq, "DENSE_MAX", 10**9)
    dense = multipliers(M, trivial=False).values
    assert arnoldi.size == fq.ARNOLDI_COUNT < dense.size
    assert np.allclose(np.abs(arnoldi), np.abs(dense[: arnoldi.size]), rtol=1e-10, atol=1e-14)
    assert_matches(arnoldi, dense[: fq.ARNOLDI_COUNT - 1], 1e-10)
    # the structured map (copy rows gathered, not stored) has the same matrix and multipliers
    structured = fq.monodromy_map(problem.mesh, u[-1], problem.variational_blocks(u, V))
    assert structured.copied.size > structured.solved.size  # the delay is six periods
    assert np.array_equal(structured.dense(), M)
    assert np.array_equal(multipliers(structured, trivial=False).values, dense)  # DENSE_MAX still 10**9
    monkeypatch.undo()
    assert_matches(multipliers(structured, trivial=False).values, dense[: fq.ARNOLDI_COUNT - 1], 1e-10)


def test_all_multipliers_where_the_arnoldi_shortlist_could_miss_the_trivial_one():
    """Thirty eigenvalues of modulus 0.95-1.1 in a large matrix: the leading twelve do not
    reach below SHORTLIST_MIN, so the one nearest 1 might be left out: all are computed."""
    rng = np.random.default_rng(3)
    n = fq.DENSE_MAX + 100
    diagonal = np.concatenate([np.linspace(0.95, 1.1, 30), rng.uniform(0, 0.3, n - 30)])
    Q = np.linalg.qr(rng.standard_normal((n, n)))[0]
    mu = multipliers(Q @ np.diag(diagonal) @ Q.T).values
    assert mu.size == n
    assert np.allclose(np.sort(np.abs(mu))[::-1][:30], np.sort(diagonal)[::-1][:30], atol=1e-10)


@pytest.fixture(scope="module")
def section_with_multipliers(damped):
    p = damped.model
    s = continuation_settings(damped)
    points = cstage.hopf_points_at(p, 0.15, None, s, hopf_settings())
    rows, orbits = cstage.continue_section(cstage.SectionTask(p, 0.15, tuple(points), s))
    branches, orbits = pd.DataFrame(rows, columns=cstage.BRANCH_COLUMNS), pd.concat(orbits, ignore_index=True)
    table = fstage.compute_floquet(p, branches, orbits, s.intervals, s.degree, SERIAL)
    return branches, orbits, table


def test_largest_multiplier_matches_the_simulated_decay_of_a_perturbation(damped, section_with_multipliers):
    """On the stable part of the l = 0.15 m branch, at the point with μ_max nearest 0.95:
    the decay rate -ln μ / T against a perturbation followed by the simulator (fine step)."""
    branches, orbits, table = section_with_multipliers
    row = table.iloc[np.argmin(np.abs(table["mu_max"] - 0.95))]
    b = branches[branches["point"] == row["point"]].iloc[0]
    o = orbits[orbits["point"] == row["point"]]
    assert row["trivial_error"] < 1e-2 and row["stable"]
    factor = sim.perturbation_factor(
        damped.model, b["V"], 0.15, o["psi"].to_numpy(), o["Omega"].to_numpy(), b["T"], periods=30, substeps=3
    )
    assert -np.log(row["mu_max"]) == pytest.approx(-np.log(factor), rel=0.05)


def test_multipliers_change_stability_at_the_fold_only(section_with_multipliers):
    """Unstable from the subcritical Hopf point up to the fold, stable after it; the trivial
    multiplier stays near 1 everywhere."""
    branches, _, table = section_with_multipliers
    fold = branches.loc[branches["kind"] == "fold", "point"].iloc[0]
    assert not table.loc[table["point"] <= fold, "stable"].any()
    assert table.loc[table["point"] > fold, "stable"].all()
    assert table["trivial_error"].max() < 1e-2


def test_floquet_and_labels_run_the_same_on_a_dask_cluster(damped, section_with_multipliers):
    from distributed import LocalCluster

    from shimmy_cli.analysis import labels as lstage
    from shimmy_cli.config import label_settings

    branches, orbits, table = section_with_multipliers
    p, s = damped.model, continuation_settings(damped)
    ls = label_settings(sample=0, n_v=50)
    local = lstage.compute_labels(p, [0.15], branches, orbits, table, ls, (s.v_min, s.v_max), SERIAL)
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None, processes=True) as cluster:
        dask = Executor(backend="dask", scheduler=cluster.scheduler_address, progress=False)
        dask_table = fstage.compute_floquet(p, branches, orbits, s.intervals, s.degree, dask)
        dask_labels = lstage.compute_labels(p, [0.15], branches, orbits, table, ls, (s.v_min, s.v_max), dask)
    pd.testing.assert_frame_equal(table, dask_table)
    for a, b in zip(local, dask_labels, strict=True):
        pd.testing.assert_frame_equal(a, b)


def _mathieu_multipliers(alpha, c=0.1, beta=0.2, mesh=PeriodicMesh(40, 3)):
    """Multipliers of x'' + c x' + (α + β cos t) x = 0 (period 2π) from our monodromy."""
    N = mesh.size
    t = 2 * np.pi * np.arange(N) / N
    B = np.zeros((N, 1, 2, 2))
    B[:, 0, 0, 1] = 1.0
    B[:, 0, 1, 0] = -(alpha + beta * np.cos(t))
    B[:, 0, 1, 1] = -c
    return fq.multipliers(fq.monodromy(mesh, 2 * np.pi, B), trivial=False)


def _mathieu_pd_oracle(c=0.1, beta=0.2):
    """α where a multiplier is -1, by scipy's integrator (independent of the collocation):
    det(M + I) = 0 on both edges of the first instability tongue near α = 1/4."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    def g(alpha):
        def rhs(t, y):
            x = y.reshape(2, 2)
            A = np.array([[0.0, 1.0], [-(alpha + beta * np.cos(t)), -c]])
            return (A @ x).ravel()

        M = solve_ivp(rhs, (0, 2 * np.pi), np.eye(2).ravel(), rtol=1e-11, atol=1e-12).y[:, -1].reshape(2, 2)
        return np.linalg.det(M + np.eye(2))

    return brentq(g, 0.01, 0.25), brentq(g, 0.25, 0.5)


def test_period_doubling_detected_where_a_multiplier_passes_minus_one():
    """A damped Mathieu oscillator: its first tongue is bounded by period doublings at known α."""
    alphas = np.arange(0.01, 0.5, 0.01)
    lead = [fq.leading(_mathieu_multipliers(a)) for a in alphas]
    events = fq.crossings(lead)
    assert [e.kind for e in events] == ["period_doubling", "period_doubling"]
    found = [alphas[e.point] + e.fraction * 0.01 for e in events]
    for a_found, a_true in zip(found, _mathieu_pd_oracle(), strict=True):
        assert a_found == pytest.approx(a_true, abs=2e-3)
    for e in events:
        assert e.multiplier == pytest.approx(-1.0, abs=1e-9)


def test_crossings_classify_fold_and_torus():
    # a real multiplier through +1 at a third of the step, a complex pair out at half of the next
    lead = [
        np.array([0.97, 0.9 * np.exp(1j), 0.9 * np.exp(-1j)]),
        np.array([1.06, 0.95 * np.exp(1j), 0.95 * np.exp(-1j)]),
        np.array([1.1, 1.05 * np.exp(1.1j), 1.05 * np.exp(-1.1j)]),
    ]
    events = fq.crossings(lead)
    assert [(e.kind, e.point) for e in events] == [("fold", 0), ("torus", 1)]
    assert events[0].fraction == pytest.approx(0.03 / 0.09)
    assert events[1].fraction == pytest.approx(0.5)
    assert events[1].multiplier.imag > 0 and np.angle(events[1].multiplier) == pytest.approx(1.05, abs=0.01)


def test_a_shifted_orbit_is_its_collocation_polynomial_a_fraction_of_a_step_later(undamped):
    """OrbitProblem.shifted against the exact shift of a smooth orbit (degree 3: error ~ h^4)."""
    problem = OrbitProblem(undamped.model, 0.15, PeriodicMesh(40, 3))
    theta, T = problem.mesh.points, 0.2
    u = np.concatenate([np.cos(2 * np.pi * theta), 0.01 * np.sin(2 * np.pi * theta) ** 3, [T]])
    later = (theta + 0.3 / problem.N) % 1.0
    exact = np.concatenate([np.cos(2 * np.pi * later), 0.01 * np.sin(2 * np.pi * later) ** 3, [T]])
    assert np.max(np.abs(problem.shifted(u, 0.3) - exact)) < 1e-6
    assert np.max(np.abs(problem.shifted(u, 0.0) - u)) < 1e-14


@pytest.fixture(scope="module")
def sliding_orbit(undamped):
    """A large cycle of paper-undamped at l = 0.15 m, V = 0.7983 m/s (ψ_max 0.0106 rad, sliding
    over much of the patch, its sliding zones retreating within the period), on 40 intervals."""
    problem = OrbitProblem(undamped.model, 0.15, PeriodicMesh(40, 3))
    V = 0.798288
    u, ok = problem.solve(V, problem.guess(0.010584, 2 * np.pi / 0.140328))
    assert ok and abs(problem.amplitude(u) - 0.010584) < 1e-4
    return problem, u, V


def test_the_phase_average_brings_the_trivial_multiplier_of_a_sliding_orbit_to_one(sliding_orbit):
    """The trivial multiplier of an autonomous orbit is exactly 1 (the oracle). Without the
    average over the tips' entry phase the sliding's kinks leave it 7e-3 from 1 on this mesh (the
    hard case this test is about); with 8 phases it is within the Floquet stage's tolerance."""
    problem, u, V = sliding_orbit
    plain = fstage.orbit_multipliers(problem, u, V, phases=1)
    averaged = fstage.orbit_multipliers(problem, u, V, phases=8)
    assert plain.trivial_error > 3e-3
    assert averaged.trivial_error < 1e-3


def test_the_phase_averaged_leading_multiplier_is_the_fine_meshs(sliding_orbit):
    """μ_max on 40 intervals with the average agrees with 160 intervals within 1e-3; without it,
    40 intervals are 7e-3 off (and 160 are still 2e-3 off)."""
    problem, u, V = sliding_orbit
    fine, u_fine = fstage.refined_orbit(problem, u, V, 160)
    reference = fstage.orbit_multipliers(fine, u_fine, V, phases=8)
    assert reference.trivial_error < 2e-4
    assert abs(fstage.orbit_multipliers(problem, u, V, phases=8).mu_max - reference.mu_max) < 1e-3
    assert abs(fstage.orbit_multipliers(problem, u, V, phases=1).mu_max - reference.mu_max) > 3e-3


def test_the_two_mesh_estimate_of_mu_max_shows_what_the_phase_average_gains(sliding_orbit):
    """mu_max_error from a second mesh (160 intervals): large for the plain variational
    equation on this sliding cycle (its μ_max is 7e-3 off), small with the average."""
    problem, u, V = sliding_orbit
    plain = fstage.trusted_multipliers(
        problem, u, V, floquet_settings(max_intervals=40, phases=1, max_phases=1, check_intervals=160)
    )
    averaged = fstage.trusted_multipliers(
        problem, u, V, floquet_settings(max_intervals=40, phases=8, max_phases=32, check_intervals=160)
    )
    assert plain.intervals == averaged.intervals == 40
    assert plain.mu_max_error > 3e-3 and averaged.mu_max_error < 1e-3


def test_floquet_reports_mu_max_error_where_a_second_mesh_was_solved(damped, section_with_multipliers):
    branches, orbits, table = section_with_multipliers
    refined = table["intervals"] > 40
    assert table.loc[~refined, "mu_max_error"].isna().all()  # the default solves no second mesh
    few = branches[branches["point"] % 6 == 0]
    s = continuation_settings(damped)
    checked = fstage.compute_floquet(
        damped.model, few, orbits, s.intervals, s.degree, SERIAL, floquet_settings(damped, check_intervals=80)
    )
    assert len(checked) == len(few) and np.isfinite(checked["mu_max_error"]).all()
    assert checked["mu_max_error"].max() < 1e-2
    with pytest.raises(ShimmyInputError, match="check_intervals"):
        floquet_settings(damped, check_intervals=2)


def test_the_note_counts_the_points_next_to_a_fold_and_with_a_retreating_zone():
    from shimmy_cli.reports import _reasons

    off = pd.DataFrame(dict(mu_max=[0.99, 1.03, 1.2, 0.5], contact=["resticking", "resticking", "grazing", "sliding"]))
    text = _reasons(off)
    assert "2 lie next to a fold" in text
    assert "2 have a sliding zone that retreats" in text and "1 graze" in text
    assert "retreats" not in _reasons(off.assign(contact=""))  # a tyre without the classification
