"""Limit cycles by collocation and continuation, judged by the simulator and the Hopf stage."""

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from shimmy_cli import store
from shimmy_cli.analysis import branches as cstage
from shimmy_cli.cli import app
from shimmy_cli.config import continuation_settings, hopf_settings
from shimmy_cli.executor import SERIAL, Executor
from shimmy_cli.model import linear
from shimmy_cli.model import simulate as sim
from shimmy_cli.model.orbit import OrbitProblem
from shimmy_cli.numerics.collocation import PeriodicMesh
from shimmy_cli.stages import hopf as hopf_stage

L = 0.15


@pytest.fixture(scope="module")
def section(damped):
    """The damped section at l = 0.15 m: one branch from the subcritical Hopf point at
    0.645 m/s through a fold to the supercritical one at 0.834 m/s."""
    s = continuation_settings(damped)
    points = cstage.hopf_points_at(damped.model, L, None, s, hopf_settings())
    rows, orbits = cstage.continue_section(cstage.SectionTask(damped.model, L, tuple(points), s))
    return pd.DataFrame(rows, columns=cstage.BRANCH_COLUMNS), points, pd.concat(orbits, ignore_index=True)


def orbit_at(p, V, amplitude_guess, omega_guess, mesh=(40, 3)):
    problem = OrbitProblem(p, L, PeriodicMesh(*mesh))
    u, ok = problem.solve(V, problem.guess(amplitude_guess, omega_guess))
    assert ok
    return problem, u


def simulated_cycle(p, V, kick=0.05, t_end=40.0):
    run = sim.simulate(p, V, L, t_end, psi0=kick)
    late = run.t > 0.7 * t_end
    t, psi = run.t[late], run.psi[late]
    up = np.flatnonzero((psi[:-1] < 0) & (psi[1:] >= 0))
    crossings = t[up] - psi[up] * (t[up + 1] - t[up]) / (psi[up + 1] - psi[up])
    return sim.late_amplitude(run.t, run.psi), float(np.mean(np.diff(crossings)))


def test_stable_branch_point_matches_the_simulated_limit_cycle(damped, section):
    """The point of the upper (stable) part of the branch nearest 0.62 m/s, against the cycle
    the simulator settles on after a large kick at that point's speed."""
    branches, _, orbits = section
    fold_point = branches.loc[branches["kind"] == "fold", "point"].iloc[0]
    upper = branches[branches["point"] > fold_point]
    pt = upper.iloc[np.argmin(np.abs(upper["V"] - 0.62))]
    amp_sim, period_sim = simulated_cycle(damped.model, pt["V"])
    assert pt["psi_max"] == pytest.approx(amp_sim, rel=0.02)
    assert pt["T"] == pytest.approx(period_sim, rel=0.01)
    orbit = orbits[orbits["point"] == pt["point"]]
    assert orbit["psi"].abs().max() == pytest.approx(pt["psi_max"])


def test_refining_the_mesh_changes_psi_max_by_less_than_half_a_percent(damped):
    p, V = damped.model, 0.62
    ref = [orbit_at(p, V, 0.013, 42.2, mesh) for mesh in ((40, 3), (60, 3), (40, 4))]
    amps = [problem.amplitude(u) for problem, u in ref]
    assert max(abs(a / amps[0] - 1) for a in amps[1:]) < 0.005


def test_dense_fd_jacobian_agrees_with_the_analytic_one(damped):
    problem, u = orbit_at(damped.model, 0.62, 0.013, 42.2)
    fd = OrbitProblem(damped.model, L, problem.mesh, jacobian_method="dense-fd")
    Ja, Jf = problem.jacobian_matrix(u, 0.62), fd.jacobian_matrix(u, 0.62)
    assert np.max(np.abs(Ja - Jf)) < 1e-4 * np.max(np.abs(Ja))


def test_branch_connects_the_hopf_points_and_leaves_on_the_cone(damped, section):
    branches, points, _ = section
    assert branches["branch_id"].nunique() == 1  # the second Hopf point is reached, not restarted
    b = branches.sort_values("point")
    assert b["kind"].iloc[0] == "hopf" and b["kind"].iloc[-1] == "hopf" and b["converged"].all()
    (V1, w1, slope1, _), (V2, w2, slope2, _) = points
    assert b["V"].iloc[-1] == pytest.approx(V2, abs=0.02)
    first = b.iloc[:4]
    measured = np.polyfit(first["V"], first["psi_max"], 1)[0]
    assert measured == pytest.approx(slope1, rel=0.1)  # the cone of the Hopf stage


def test_fold_below_the_lower_critical_speed_matches_the_simulated_decay_speed(damped, section):
    branches, points, _ = section
    folds = branches[branches["kind"] == "fold"]
    assert len(folds) == 1
    V_fold = folds["V"].iloc[0]
    assert V_fold < points[0][0] - 0.02  # a bistable band below the linear boundary
    p = damped.model
    above = sim.simulate(p, V_fold * 1.01, L, 40.0, psi0=0.05)
    below = sim.simulate(p, V_fold * 0.99, L, 40.0, psi0=0.05)
    assert sim.classify(above.t, above.psi, 0.05) == "cycle"  # the stable cycle still exists
    assert sim.classify(below.t, below.psi, 0.05) == "rest"  # and is gone 1 % lower


def quick(damped, **kw):
    s = continuation_settings(damped, max_points=6, caster_lengths=(0.15, 0.25), **kw)
    return s, [0.15, 0.25]


def test_jobs_and_dask_give_identical_results(damped):
    from distributed import LocalCluster

    s, sections = quick(damped)
    hs = hopf_settings()
    one = cstage.compute_continuation(damped.model, None, s, hs, SERIAL)
    two = cstage.compute_continuation(damped.model, None, s, hs, Executor(jobs=2, progress=False))
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None, processes=True) as cluster:
        dask = cstage.compute_continuation(
            damped.model, None, s, hs, Executor(progress=False, backend="dask", scheduler=cluster.scheduler_address)
        )
    for a, b, c in zip(one, two, dask, strict=True):
        pd.testing.assert_frame_equal(a, b)
        pd.testing.assert_frame_equal(a, c)
    assert len(one[0]) > 6


@pytest.mark.parametrize("config, lengths", [("damped", (0.25,)), ("undamped", (0.065,))])
def test_a_sections_lobes_side_by_side_give_the_tables_of_one_task_a_section(request, monkeypatch, config, lengths):
    """Two lobes at l = 0.25 m (damped: 4 Hopf points, 2 branches) and the undamped chessboard at
    0.065 m (6 Hopf points, 4 branches, not all joining neighbours): the branches followed on
    two workers, then each section completed, equal the sections followed one task each."""
    cfg = request.getfixturevalue(config)
    s, hs = continuation_settings(cfg, caster_lengths=lengths), hopf_settings(cfg)
    one = cstage.compute_continuation(cfg.model, None, s, hs, SERIAL)
    calls, needs_more = [], cstage.needs_more
    monkeypatch.setattr(cstage, "needs_more", lambda t, traced: calls.append(sorted(traced)) or needs_more(t, traced))
    two = cstage.compute_continuation(cfg.model, None, s, hs, Executor(jobs=2, progress=False))
    for a, b in zip(one, two, strict=True):
        pd.testing.assert_frame_equal(a, b)
    assert calls == ([[0, 2]] if config == "damped" else [[0, 2, 4]])  # the points followed side by side
    assert one[0]["branch_id"].nunique() == (2 if config == "damped" else 4)


def test_continue_command_writes_tables_and_is_cached(tmp_path, damped, monkeypatch):
    out = tmp_path / "out"
    base = ["--config", str(damped.path), "--out", str(out), "--quiet"]
    grid = ["--v-min", "0.5", "--v-max", "1.0", "--n-v", "30", "--l-min", "0.15", "--l-max", "0.25", "--n-l", "2"]
    assert CliRunner().invoke(app, ["chart", *base, *grid]).exit_code == 0
    assert CliRunner().invoke(app, ["hopf", *base]).exit_code == 0
    cfg = tmp_path / "short.toml"
    cfg.write_text(damped.path.read_text() + "\n[continuation]\nmax_points = 5\n")
    args = ["continue", "--config", str(cfg), "--out", str(out), "--quiet", "--caster-length", "0.15"]
    # the hopf table was made with the paper config: same model, so the hash matches
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    branches, meta = store.read_table(out / "branches.parquet")
    orbits, _ = store.read_table(out / "orbits.parquet")
    folds, _ = store.read_table(out / "folds.parquet")
    assert list(branches.columns) == cstage.BRANCH_COLUMNS
    assert {"l", "branch_id", "point", "t", "psi", "Omega"} <= set(orbits.columns)
    assert {"l", "V", "psi_max", "fold_id"} <= set(folds.columns)
    assert len(orbits) == len(branches) * 120 and meta["settings"]["max_points"] == 5
    assert (out / "surface.png").is_file() and (out / "sections.png").is_file()

    def must_not_run(*a, **k):
        raise AssertionError("recomputed despite the cache")

    monkeypatch.setattr(cstage, "continue_section", must_not_run)
    assert CliRunner().invoke(app, args).exit_code == 0


@pytest.mark.parametrize(
    "args, message",
    [
        (["--jacobian", "magic"], "--jacobian 'magic' must be 'analytic' or 'dense-fd'"),
        (["--v-min", "0"], "towing speed V must be positive"),
        (["--backend", "mpi"], "--backend 'mpi' must be 'loky' or 'dask'"),
        (["--backend", "dask"], "--backend dask needs --scheduler"),
    ],
)
def test_continue_bad_input(tmp_path, damped, args, message):
    out = tmp_path / "o"
    result = CliRunner().invoke(
        app, ["continue", "--config", str(damped.path), "--out", str(out), "--quiet", "--caster-length", "0.15", *args]
    )
    assert result.exit_code == 2, result.output
    assert message in result.output


def test_hopf_points_from_the_table_when_the_section_is_on_the_chart_grid(damped):
    p = damped.model
    s = continuation_settings(damped)
    V, w = linear.exact_boundaries(p, L, s.v_min, s.v_max)[0]
    row = hopf_stage.hopf_point(p, L, V, w, hopf_settings()) | {"curve_id": 0}
    table = pd.DataFrame([row], columns=hopf_stage.COLUMNS)
    assert cstage.hopf_points_at(p, L, table, s, hopf_settings()) == [
        (row["V"], row["omega"], row["cone_slope"], row["criticality"])
    ]
    assert len(cstage.hopf_points_at(p, L + 0.01, table, s, hopf_settings())) == 2  # off the grid: evaluated


def test_wild_newton_iterates_fail_cleanly_instead_of_hanging(damped):
    """A Newton step to T <= 0 or to a mesh step so short that the patch takes thousands of
    steps to cross (which once made one section take minutes) is a failed step, not a crash."""
    problem = OrbitProblem(damped.model, L, PeriodicMesh(40, 3))
    u = problem.guess(2e-3, 50.0)
    for T in (-0.1, 1e-6):
        bad = u.copy()
        bad[-1] = T
        _, ok = problem.solve(0.7, bad, max_iter=3)
        assert not ok


@pytest.mark.parametrize("caster_length", [0.1069, 0.1125, 0.125])
def test_short_caster_sections_run_hopf_to_hopf(damped, caster_length):
    """Near the tip of the D-shaped domain (two Hopf points 0.08-0.13 m/s apart), the branch
    from the lower Hopf point reaches the upper one, with one fold; in this range the tips'
    lifetime passes through one period (a Jacobian once wrapped wrongly exactly there, and the
    branch from each end stopped half way). At l = 0.1069 m the two are 0.02 m/s apart and the
    cycles stay below the default start amplitude (the start there found one cycle and no step)."""
    s = continuation_settings(damped)
    points = cstage.hopf_points_at(damped.model, caster_length, None, s, hopf_settings())
    assert len(points) == 2
    exact = [V for V, _ in linear.exact_boundaries(damped.model, caster_length, s.v_min, s.v_max)]
    rows, _ = cstage.continue_section(cstage.SectionTask(damped.model, caster_length, tuple(points), s))
    b = pd.DataFrame(rows, columns=cstage.BRANCH_COLUMNS)
    assert b["branch_id"].nunique() == 1 and "end" not in set(b["kind"])
    assert b["kind"].iloc[-1] == "hopf"
    ends = sorted([b["V"].iloc[0], b["V"].iloc[-1]])
    assert ends == pytest.approx(exact, abs=0.2 * (exact[1] - exact[0]))  # from one exact Hopf point to the other
    if caster_length > 0.11:
        assert (b["kind"] == "fold").sum() == 1


def test_a_branch_in_the_chessboard_stays_in_its_lobe(undamped):
    """paper-undamped, l = 0.239 m: the branch from the subcritical Hopf point at 0.208 m/s
    returns to the supercritical one at 0.229 m/s, the lobe's other end. Without the step limit
    (half the gap to the neighbouring Hopf points) one step went from 0.203 to 0.280 m/s, onto
    the next lobe's branch."""
    l = 0.23875
    s = continuation_settings(undamped)
    points = cstage.hopf_points_at(undamped.model, l, None, s, hopf_settings(undamped))
    speeds = np.sort([pt[0] for pt in points])
    V_cr, omega, cone, crit = min(points, key=lambda pt: abs(pt[0] - 0.208))
    upper = speeds[np.searchsorted(speeds, V_cr) + 1]
    assert crit == "sub" and upper == pytest.approx(0.229, abs=1e-3)
    assert cstage.step_limit(speeds, V_cr) == pytest.approx(0.5 * min(upper - V_cr, V_cr - speeds[speeds < V_cr][-1]))
    problem = OrbitProblem(undamped.model, l, PeriodicMesh(s.intervals, s.degree))
    branch = cstage.follow_branch(problem, V_cr, omega, cone, s, cstage.step_limit(speeds, V_cr))
    V = np.array([pt.p for pt in branch.points])
    assert branch.status == "stopped" and V[-1] == pytest.approx(upper, abs=5e-3)
    assert V.max() < upper + 1e-3 and np.abs(np.diff(V)).max() < cstage.step_limit(speeds, V_cr)


def test_dearest_items_start_first_and_results_keep_the_items_order():
    calls = []

    def work(x):
        calls.append(x)
        return x * 10

    items = [3, 1, 4, 1.5, 9, 2]
    assert SERIAL.map(work, items, cost=lambda x: x) == [x * 10 for x in items]
    assert calls == sorted(items, reverse=True)


def test_fold_curves_are_not_linked_across_a_section_without_folds():
    folds = pd.DataFrame(dict(l=[0.1, 0.2, 0.3], V=[0.50, 0.51, 0.52], psi_max=[0.1, 0.1, 0.1]))
    assert len(set(cstage.link_folds(folds, [0.1, 0.2, 0.3]))) == 1
    gap = folds.drop(index=1)
    assert len(set(cstage.link_folds(gap, [0.1, 0.3]))) == 1  # neighbouring sections
    assert len(set(cstage.link_folds(gap, [0.1, 0.2, 0.3]))) == 2  # the section at 0.2 has no fold


def test_a_branch_that_runs_onto_an_earlier_ones_cycles_ends_joined():
    """A section's second branch that, from its fifth point on, retraces the first one's
    cycles (points between the first one's, as a continuation with other steps lands) is cut
    there and marked joined to branch 0; one that runs beside it (1 % of the section's spread
    away) is not."""
    from shimmy_cli.analysis.branches import _joins

    s = np.linspace(0.0, 1.0, 30)
    first = [dict(V=0.3 + 0.2 * t, T=0.2 - 0.05 * t, psi_max=0.01 * np.sin(np.pi * t)) for t in s]
    own = [dict(V=0.25 + 0.01 * k, T=0.19, psi_max=0.002 * k) for k in range(4)]
    retrace = [dict(V=0.3 + 0.2 * t, T=0.2 - 0.05 * t, psi_max=0.01 * np.sin(np.pi * t)) for t in s[5:15] + 0.013]
    assert _joins(own + retrace, [first]) == (4, 0)
    beside = [r | dict(V=r["V"] + 0.01 * 0.25) for r in retrace]
    assert _joins(own + beside, [first]) is None


def test_a_branch_that_turns_back_onto_itself_at_a_corner_ends_there_without_a_fold():
    """A branch that stops at a corner (a fold at a kink) and then retraces its own cycles is
    cut at the corner, marked joined to itself: the turn is no fold (the cycles on both sides
    are the same ones) and changes no stability; a smooth fold before the corner stays."""
    from shimmy_cli.analysis.branches import BranchKind, _joins, turned_back_at

    up = [dict(V=0.4 + 0.01 * k, T=0.2, psi_max=0.001 * k, kind="regular", smooth=True) for k in range(12)]
    up[3] |= dict(kind="fold", smooth=True)  # a smooth fold earlier on the branch
    up[-1] |= dict(kind="fold", smooth=False)  # the corner where it turned back
    back = [r | dict(kind="regular", smooth=True, V=r["V"] - 0.002) for r in up[::-1][1:9]]
    rows = up + back
    k, joined = _joins(rows, [])
    assert joined == 0 and k > len(up) - 1
    assert turned_back_at(rows, k) == len(up) - 1
    assert rows[turned_back_at(rows, k)]["kind"] == BranchKind.FOLD
    # a retrace that follows no corner is cut where it starts
    plain = [r | dict(kind="regular", smooth=True) for r in rows]
    assert turned_back_at(plain, k) == k
