"""Hopf curves in (V, l) against independent oracles: a dense winding-number scan over V,
the closed-form D at codimension-two points, the chart's boundaries."""

import numpy as np
import pytest
from oracles import axis_crossings, count_roots_right_of

from shimmy_cli.config import chart_settings, curve_settings, hopf_settings
from shimmy_cli.executor import Executor
from shimmy_cli.model import brush_linear, hopf
from shimmy_cli.model import hopf_curves as hc
from shimmy_cli.model.linear import characteristic_function
from shimmy_cli.stages import chart as chart_stage
from shimmy_cli.stages import curves as curves_stage

# caster lengths that are no scan level of the curves (levels every 0.0125 m): lobes there
# are found because the curves cross the levels, not because the scan hit them
CASES = {"undamped": ((0.2963, 0.1371), (0.1, 1.2)), "damped": ((0.2203, 0.1712), (0.3, 1.6))}
WINDOW = hc.Window(0.1, 3.0, 0.0, 0.3)


@pytest.fixture(scope="module")
def traced(request):
    cache = {}

    def get(config):
        if config.name not in cache:
            cache[config.name] = hc.trace_hopf_curves(config.model, WINDOW)
        return cache[config.name]

    return get


@pytest.mark.parametrize("cfg", ["undamped", "damped"])
def test_curves_hold_every_crossing_of_a_dense_scan(cfg, request, traced):
    """Every crossing of the imaginary axis that a dense scan over V finds (lobes 4 mm/s wide
    included, narrower than the chart's grid step of 15 mm/s) is on a Hopf curve, within 1e-4
    relative in V, and the curves have no crossing the scan lacks."""
    config = request.getfixturevalue(cfg)
    p, (ls, (v_lo, v_hi)) = config.model, CASES[cfg]
    curves = traced(config)
    total = 0
    for l in ls:
        scan = axis_crossings(p, l, v_lo, v_hi)
        on_curves = np.array([V for V, _, _ in hc.crossings_at(p, curves, l) if v_lo <= V <= v_hi])
        assert len(on_curves) == len(scan), (l, on_curves, scan)
        for V, *_ in scan:
            assert np.min(np.abs(on_curves / V - 1)) < 1e-4, (l, V)
        total += len(scan)
        if cfg == "undamped" and l > 0.29:  # the narrow low-speed lobes are there
            widths = np.diff(sorted(V for V, *_ in scan))[::2]
            assert widths.min() < 0.005
    assert total >= (20 if cfg == "undamped" else 6)


def _oracle_stability_changes(p, l, v_lo, v_hi):
    """Speeds at which rectilinear rolling changes stability at l (no root unstable on one side)."""
    return [V for V, _, below, above in axis_crossings(p, l, v_lo, v_hi) if min(below, above) == 0]


def test_a_coarse_chart_no_longer_misses_a_lobe(undamped):
    """A 24 x 13 chart of paper-undamped: its grid speeds are 0.126 m/s apart, the lobes at
    l = 0.275-0.3 m are a few mm/s wide; every stability change is a boundary point."""
    p = undamped.model
    s = chart_settings(undamped, n_v=24, n_l=13)
    _, b = chart_stage.compute_chart(p, s, Executor(jobs=2, progress=False))
    for l in (0.275, 0.3):
        exact = _oracle_stability_changes(p, l, 0.1, 1.2)
        found = np.sort(b.loc[np.isclose(b["l"], l), "V_exact"].to_numpy())
        found = found[found <= 1.2]
        assert len(found) == len(exact) >= 16, (l, found, exact)
        np.testing.assert_allclose(found, exact, rtol=1e-6)
        assert b.loc[np.isclose(b["l"], l), "inserted"].any()


def test_codimension_two_points(undamped, damped, traced):
    """hopf_hopf: D vanishes at both frequencies at one (V, l); neutral_line: on l = a."""
    p = undamped.model
    curves = traced(undamped)
    hh = hc.hopf_hopf_points(p, curves)
    assert len(hh) >= 1
    for pt in hh:
        for w in (pt["omega"], pt["omega_2"]):
            d = characteristic_function(p, 1j * w, pt["V"], pt["l"])
            assert abs(d) < 1e-8 * p.k * brush_linear.second_moment(p, pt["l"])
        assert abs(pt["omega"] - pt["omega_2"]) > 0.1
    neutral = hc.neutral_line_points(p, curves)
    assert len(neutral) >= 5 and all(pt["l"] == p.a for pt in neutral)
    assert hc.neutral_line_points(damped.model, traced(damped)) == []  # only without joint damping


def test_curves_stage_on_paper_damped(damped):
    """The stage: δ changes sign at every degenerate Hopf point (three: one at the tip of each
    unstable domain), the chart's boundary points all lie on the curves and every stability
    change at the chart's levels is a chart boundary point."""
    p = damped.model
    cs = chart_settings(damped, n_v=60, n_l=31)
    ex = Executor(jobs=2, progress=False)
    _, boundaries = chart_stage.compute_chart(p, cs, ex)
    hs = hopf_settings(damped)
    out = curves_stage.compute_curves(p, curve_settings(damped, max_gap=0.03), cs.as_dict(), boundaries, hs, ex)
    table, codim2, check = out["hopf_curves"], out["codim2"], out["chart_check"]
    assert table["curve_id"].nunique() == 3
    dh = codim2[codim2["kind"] == "degenerate_hopf"]
    assert len(dh) == 3
    for pt in dh.itertuples():
        curve = table[table["curve_id"] == pt.curve_id].sort_values("point")
        d = np.hypot(curve["V"] - pt.V, (curve["l"] - pt.l) / 0.1).to_numpy()
        i = int(np.argmin(d))
        near = curve["delta"].to_numpy()[max(i - 2, 0) : i + 3]
        assert near.min() < 0 < near.max()  # δ changes sign there
        _, delta, _ = hopf.hopf_quantities(p, pt.V, pt.l, pt.omega, hs.amplitude, hs.tips_per_patch)
        assert abs(delta) < 0.02 * np.abs(table["delta"]).max()
    assert check["on_curve"].all()
    assert check.loc[check["changes_stability"], "in_chart"].all()
    assert check["in_chart"].sum() == len(boundaries)
    # on the chart's stated error: the semi-discretised V differs from the curve by its rel_error
    both = check[check["in_chart"]]
    np.testing.assert_allclose(both["V_chart_exact"], both["V_curve"], rtol=1e-8)
    np.testing.assert_allclose(both["V_chart"] / both["V_curve"] - 1, both["chart_rel_error"], atol=1e-8)
    # crossings the chart rightly lacks: another root pair is unstable on both sides
    for row in check[~check["in_chart"]].itertuples():
        assert count_roots_right_of(p, row.V_curve, row.l, re_min=0.02) > 0


def test_resampled_chords_keep_within_max_sag_of_the_curve(damped, traced):
    """After resampling, the curve's own point half way along each chord (Newton on R = 0
    normal to the chord) lies within 2 max_sag of the chord in (V [m/s], l / 0.1 m), where
    the traced chords strayed by up to ten times that; a smaller max_sag adds points."""
    p = damped.model

    def strays(c):
        out = []
        for i in range(len(c.V) - 1):
            phi, l = hc._point_between(p, c, i, 0.5)
            V, _ = hc.speed_and_frequency(p, phi, l)
            a, b = np.array([c.V[i], c.l[i] / 0.1]), np.array([c.V[i + 1], c.l[i + 1] / 0.1])
            t, r = (b - a) / np.linalg.norm(b - a), np.array([V, l / 0.1]) - a
            out.append(abs(r[0] * t[1] - r[1] * t[0]))
        return np.array(out)

    worst_traced = max(strays(c).max() for c in traced(damped))
    assert worst_traced > 1e-3
    for max_sag in (1e-4, 3e-5):
        resampled = [hc.resample(c, 1.0, p, max_sag=max_sag) for c in traced(damped)]
        assert max(strays(c).max() for c in resampled) < 2 * max_sag
    coarse, fine = (sum(len(hc.resample(c, 1.0, p, max_sag=m).V) for c in traced(damped)) for m in (1e-4, 3e-5))
    assert sum(len(c.V) for c in traced(damped)) < coarse < fine


def test_segment_crossings_of_a_sine_and_a_line_and_of_a_figure_eight():
    """y = sin x crosses y = 0.3 where x = asin 0.3 + 2kπ or π - asin 0.3 + 2kπ; a figure
    eight (x, y) = (sin 2t, sin t) crosses itself once, at the origin."""
    x = np.linspace(0, 4 * np.pi, 2001)
    sine, line = np.column_stack([x, np.sin(x)]), np.array([[0.0, 0.3], [4 * np.pi, 0.3]])
    found = sorted(sine[i, 0] + s * (sine[i + 1, 0] - sine[i, 0]) for i, _, s, _ in hc._segment_intersections(sine, line, False))
    a = np.arcsin(0.3)
    assert np.allclose(found, [a, np.pi - a, a + 2 * np.pi, 3 * np.pi - a], atol=1e-5)
    t = np.linspace(0.01, 2 * np.pi, 777)
    eight = np.column_stack([np.sin(2 * t), np.sin(t)])
    (i, j, s, u), *rest = hc._segment_intersections(eight, eight, True)
    assert not rest and np.allclose(eight[i] + s * (eight[i + 1] - eight[i]), 0.0, atol=1e-4)
