"""What the figures show, checked on their artists: Hopf ends by criticality at ψ = 0, an
empty figure that says why, the chart's boundary unbroken where it runs along V."""

import numpy as np
import pandas as pd
from conftest import ROOT
from matplotlib.collections import LineCollection

from shimmy_cli import plotting
from shimmy_cli.config import chart_settings, load_config
from shimmy_cli.executor import Executor
from shimmy_cli.stages.chart import compute_chart


def _branch(l, bid, V, psi, start, end, V_start, V_end):
    n = len(V)
    kind = ["hopf"] + ["regular"] * (n - 2) + ["hopf"]
    return pd.DataFrame(
        dict(l=l, branch_id=bid, point=range(n), V=V, psi_max=psi, kind=kind, hopf_start=start, hopf_end=end)
        | dict(V_hopf_start=V_start, V_hopf_end=V_end)
    )


def test_sections_reach_their_hopf_points_marked_by_criticality():
    """A branch computed from ψ = 0.002 rad down to 0.0005 rad is joined (dotted) to the Hopf
    points it leaves (subcritical, 0.64 m/s) and returns to (supercritical, 0.83 m/s), both
    marked at ψ = 0 in their own colours and inside the axes; the legend names only those."""
    b = _branch(0.15, 0, [0.636, 0.6, 0.7, 0.829], [0.002, 0.013, 0.012, 0.0005], "sub", "super", 0.6441, 0.8321)
    fig = plotting.bifurcation_figure(b, None, "test")
    ax = fig.axes[0]
    dotted = [ln for ln in ax.get_lines() if ln.get_linestyle() == ":"]
    ends = sorted((tuple(ln.get_xdata()), tuple(ln.get_ydata())) for ln in dotted)
    assert ends == [((0.6441, 0.636), (0.0, 0.002)), ((0.8321, 0.829), (0.0, 0.0005))]
    markers = {ln.get_color(): list(ln.get_xdata()) for ln in ax.get_lines() if ln.get_marker() == "s"}
    assert markers == {plotting.CRITICALITY_STYLE["sub"][0]: [0.6441], plotting.CRITICALITY_STYLE["super"][0]: [0.8321]}
    lo, hi = ax.get_xlim()
    assert lo < 0.6 and hi > 0.8321  # no Hopf point outside the axes
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert not any("neutral" in t for t in labels) and not any("fold" in t for t in labels)
    assert sum(t.startswith("Hopf point, ") for t in labels) == 2 and "to the Hopf point (not computed)" in labels


def test_an_empty_continuation_draws_a_figure_that_says_why():
    empty = _branch(0.15, 0, [0.6, 0.7], [0.01, 0.01], "sub", "", 0.6, np.nan).iloc[:0]
    for fig in (plotting.bifurcation_figure(empty, None, "t"), plotting.surface_figure(empty, "t")):
        texts = [t.get_text() for ax in fig.axes for t in ax.texts]
        assert any("no limit-cycle branch" in t and "Hopf point" in t for t in texts), texts


def test_the_chart_boundary_runs_unbroken_along_the_flat_edge_of_the_low_domain():
    """paper-damped's domain below l = a has a nearly flat top edge (l ≈ 0.036 m over V =
    0.65-1.0 m/s) that rows of fixed l hardly cross: the drawn boundary covers it, in the grey
    of a boundary along V, without a gap wider than two grid steps."""
    config = load_config(ROOT / "configs" / "paper-damped.toml")
    s = chart_settings(config, v_min=0.1, v_max=2.2, n_v=90, l_min=0.0, l_max=0.05, n_l=40)
    chart, _ = compute_chart(config.model, s, Executor(jobs=1, progress=False))
    grid = plotting._signed_growth(chart)
    fig, ax = plotting._chart_axes(chart, config.model, "", grid=grid)
    assert plotting._boundary_lines(ax, grid)  # a piece along V was drawn
    (lines,) = [c for c in ax.collections if isinstance(c, LineCollection)]
    mids = np.array([seg.mean(axis=0) for seg in lines.get_segments()])
    top = mids[(mids[:, 1] > 0.03) & (mids[:, 0] > 0.65) & (mids[:, 0] < 1.0)]
    assert len(top)
    covered = np.sort(top[:, 0])
    assert covered[0] < 0.67 and covered[-1] > 0.98
    assert np.max(np.diff(covered)) < 2 * (s.v_max - s.v_min) / (s.n_v - 1)
