"""The chart stage against the exact characteristic function D(iω) = 0."""

import dataclasses

import numpy as np
import pandas as pd
import pytest
from oracles import count_roots_right_of, exact_rightmost_root

from shimmy_cli.config import chart_settings
from shimmy_cli.executor import Executor
from shimmy_cli.model import linear
from shimmy_cli.stages import chart as chart_stage

SECTIONS = {"undamped": (0.02, 0.16, 0.30), "damped": (0.02, 0.16, 0.30)}


def chart_boundaries_exact(p, l, v_min, v_max):
    """Exact crossings of the imaginary axis at which no other root is unstable:
    the points where the rectilinear motion changes stability (argument principle)."""
    out = []
    for V, _ in linear.exact_boundaries(p, l, v_min, v_max):
        if count_roots_right_of(p, V, l, re_min=0.05) == 0:
            out.append(V)
    return np.array(out)


@pytest.mark.parametrize("cfg", ["undamped", "damped"])
def test_boundaries_match_exact_roots_none_missed(cfg, request):
    config = request.getfixturevalue(cfg)
    p = config.model
    ls = SECTIONS[cfg]
    settings = chart_settings(config, v_min=0.2, v_max=3.0, n_v=150, l_min=ls[0], l_max=ls[-1], n_l=len(ls))
    chart, b = chart_stage.compute_chart(p, settings, Executor(jobs=1, progress=False))
    assert len(chart) == 150 * len(ls)
    total = 0
    for l in ls:
        exact = chart_boundaries_exact(p, l, settings.v_min, settings.v_max)
        found = np.sort(b.loc[np.isclose(b["l"], l), "V"].to_numpy())
        assert len(found) == len(exact), (l, found, exact)  # none missed, none spurious
        np.testing.assert_allclose(found, exact, rtol=5e-3)
        total += len(exact)
    assert total >= (12 if cfg == "undamped" else 6)
    # the stage's own polish on D agrees with the independent oracle too
    assert np.nanmax(np.abs(b["rel_error"])) < 5e-3


def test_crossing_direction_matches_exact_sensitivity(damped):
    p = damped.model
    settings = chart_settings(damped, v_min=0.2, v_max=3.0, n_v=80, l_min=0.16, l_max=0.3, n_l=2)
    _, b = chart_stage.compute_chart(p, settings, Executor(jobs=1, progress=False))
    assert len(b) >= 4
    for row in b.itertuples():
        dlam_dV = linear.speed_sensitivity(p, 1j * row.omega_exact, row.V_exact, row.l)
        assert np.sign(dlam_dV.real) == row.crossing


def test_narrow_lobe_between_grid_points_is_found(damped):
    """Near the tip of the damped unstable domain a whole lobe (0.584-0.624 m/s) falls between
    grid speeds 0.52, 0.66, 0.80: every grid point is stable, the lobe is still found."""
    p, l = damped.model, 0.108
    exact = chart_boundaries_exact(p, l, 0.5, 0.8)
    assert len(exact) == 2 and exact[1] - exact[0] < 0.05
    settings = chart_settings(damped, v_min=0.52, v_max=0.80, n_v=3, l_min=l, l_max=l + 0.0001, n_l=2)
    chart, b = chart_stage.compute_chart(p, settings, Executor(jobs=1, progress=False))
    assert chart["stable"].all()
    found = np.sort(b.loc[np.isclose(b["l"], l), "V"].to_numpy())
    np.testing.assert_allclose(found, exact, rtol=5e-3)


def test_undamped_chessboard_above_a_and_strip_below(undamped):
    p = undamped.model
    settings = chart_settings(undamped, v_min=0.2, v_max=3.0, n_v=120, l_min=0.0, l_max=0.3, n_l=13)
    chart, b = chart_stage.compute_chart(p, settings, Executor(jobs=2, progress=False))
    above = chart[chart["l"] > p.a + 0.02]
    for _, section in above.groupby("l"):
        flips = np.count_nonzero(np.diff(section.sort_values("V")["stable"].astype(int)))
        assert flips >= 4  # alternating stable / unstable domains along V
    below = chart[(chart["l"] < p.a - 0.01) & (chart["V"] > 0.6)]
    assert not below["stable"].any()  # the unstable strip below l = a
    # crossings alternate in direction along each section
    for _, section in b[b["l"] > p.a].groupby("l"):
        c = section.sort_values("V")["crossing"].to_numpy()
        assert np.all(c[1:] == -c[:-1])


def test_damped_unstable_domains_are_bounded(damped):
    p = damped.model
    settings = chart_settings(damped, v_min=0.1, v_max=3.0, n_v=80, l_min=0.0, l_max=0.3, n_l=16)
    chart, _ = chart_stage.compute_chart(p, settings, Executor(jobs=2, progress=False))
    unstable = chart[~chart["stable"]]
    assert len(unstable) > 0
    assert unstable["V"].max() < 2.5  # stable again at high speed: bounded in V
    assert chart.loc[np.isclose(chart["l"], 0.1), "stable"].all()  # stable section between them


@pytest.mark.parametrize("cfg", ["undamped", "damped"])
def test_fast_and_dense_eigenvalues_give_the_same_chart(cfg, request):
    """The dominant eigenvalue by Newton on the characteristic function (verified by the
    argument principle) against all eigenvalues of every map: same flags, radii to 1e-10."""
    p = request.getfixturevalue(cfg).model
    grids = {}
    for method in ("fast", "dense"):
        s = chart_settings(v_min=0.1, v_max=3.0, n_v=12, l_min=0.0, l_max=0.3, n_l=9, method=method)
        grids[method] = chart_stage.compute_chart(p, s, Executor(jobs=2, progress=False))
    fast, dense = grids["fast"][0], grids["dense"][0]
    assert (fast["stable"] == dense["stable"]).all()
    np.testing.assert_allclose(fast["spectral_radius"], dense["spectral_radius"], rtol=1e-10, atol=0)
    pd.testing.assert_frame_equal(grids["fast"][1], grids["dense"][1], rtol=1e-8)


def test_the_fast_root_is_refused_when_it_is_not_dominant(damped):
    """Newton started next to a subdominant eigenvalue converges to it; the argument principle
    then counts the eigenvalues outside its circle (as many as the dense eigenvalues show) and
    refuses it: the result is the dominant eigenvalue (Newton from where |c| dips outside the
    circle) or None (the caller takes the dense path), never the subdominant one."""
    from shimmy_cli.model import linear
    from shimmy_cli.numerics import characteristic_kernels as kernels
    from shimmy_cli.numerics.semidiscretisation import ReducedCharacteristic, dominant_root, one_step_map

    p, V, l = damped.model, 0.7, 0.15
    r = int(linear.semi_discretisation_steps(p, V, l, 24, 20))
    system = linear._state_space(p, V, l)
    z = np.linalg.eigvals(one_step_map(*system, r))
    order = np.argsort(-np.abs(z))
    dominant = z[order[0]]
    second = next(w for w in z[order] if abs(abs(w) - abs(dominant)) > 1e-6 and abs(w.imag) > 0)
    chi = ReducedCharacteristic(*system, r)
    assert dominant_root(chi, dominant * (1 + 1e-4))[0] == pytest.approx(dominant, rel=1e-12)
    radius = abs(second) * (1 + 1e-7)
    outside, _ = kernels._roots_outside(*chi.blocks, radius, np.array([second, second.conjugate()]), 20_000)
    assert outside == int(np.sum(np.abs(z) > radius)) > 0
    found, roots = dominant_root(chi, second * (1 + 1e-6))
    assert roots[0] == pytest.approx(second, rel=1e-9)
    assert found is None or abs(found) == pytest.approx(abs(dominant), rel=1e-12)


@pytest.mark.parametrize(
    "cfg, change",
    [("undamped", {"a": 0.07}), ("damped", {"a": 0.04, "b_t": 0.4})],  # not the paper's configs
    ids=["undamped-a0.07", "damped-a0.04-bt0.4"],
)
def test_flags_near_the_boundaries_agree_with_the_exact_rightmost_root(cfg, change, request):
    """Next to a boundary the semi-discretised rate sits ~0.01 1/s below the exact one, so its
    sign alone misflags points; the chart decides those by the exact root count. Every grid
    point whose exact rightmost root (Chebyshev collocation + Newton on the closed-form D) or
    whose chart rate lies within 0.05 1/s of zero is flagged as that root says; with the exact
    decision switched off (exact_margin = 0) some are not, so this test can tell."""
    config = request.getfixturevalue(cfg)
    p = dataclasses.replace(config.model, **change)
    settings = chart_settings(config, v_min=0.3, v_max=2.5, n_v=45, l_min=0.01, l_max=0.3, n_l=30)
    chart, _ = chart_stage.compute_chart(p, settings, Executor(jobs=1, progress=False))
    semi, _ = chart_stage.compute_chart(p, dataclasses.replace(settings, exact_margin=0.0), Executor(jobs=1, progress=False))
    candidates = np.abs(semi["growth_rate"].to_numpy()) < 0.1
    rows = chart[candidates]
    truth = np.array([exact_rightmost_root(p, V, l).real for V, l in zip(rows["V"], rows["l"], strict=True)])
    near = (np.abs(truth) < 0.05) | (np.abs(rows["growth_rate"].to_numpy()) < 0.05)
    assert near.sum() >= 20
    flags, truth_stable = rows["stable"].to_numpy()[near], truth[near] < -1e-9  # a root on the axis: not stable
    assert np.array_equal(flags, truth_stable), rows[near][flags != truth_stable]
    assert (semi["stable"].to_numpy()[candidates][near] != truth_stable).sum() >= 1
    # where decided exactly, the rate is the exact root's
    decided = rows["exact"].to_numpy() & near
    np.testing.assert_allclose(rows["growth_rate"].to_numpy()[decided], truth[decided], atol=1e-6)
