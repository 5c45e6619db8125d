"""The design answer (`shimmy design`) at the paper's caster, l = 0.15 m, for the joint damping
b_t, against oracles that do not use the design code: the exact rightmost root (its sign at the
top speed as b_t varies), a section continued at the global end, and the simulator on both sides
of that end."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.optimize import brentq
from typer.testing import CliRunner

from shimmy_cli import store
from shimmy_cli.analysis.branches import BranchKind, compute_continuation
from shimmy_cli.cli import app
from shimmy_cli.config import continuation_settings, design_settings, hopf_settings, load_config, with_plane
from shimmy_cli.design import run_design
from shimmy_cli.executor import SERIAL
from shimmy_cli.model import linear
from shimmy_cli.model import simulate as sim

L, TOP = 0.15, 0.65  # m, m/s


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    """paper-damped with a coarser chart grid (the design's planes run faster)."""
    folder = tmp_path_factory.mktemp("design-config")
    text = Path("configs/paper-damped.toml").read_text().replace("n_v = 200", "n_v = 80").replace("n_l = 150", "n_l = 40")
    (folder / "caster.toml").write_text(text)
    return load_config(folder / "caster.toml")


@pytest.fixture(scope="module")
def design(config, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("design")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SHIMMY_CACHE_DIR", str(tmp / "cache"))
        s = design_settings(config, v_min=0.3, v_max=TOP, l_min=L, l_max=L, n_l=1, p_min=0.3, p_max=1.2, n_sections=4)
        table, paths, planes = run_design(config, s, tmp / "out", SERIAL)
        wide, _, again = run_design(config, replace(s, v_max=1.6), tmp / "out", SERIAL)
    return s, table, paths, wide, again


def _row(table, kind):
    (row,) = table[table["kind"] == kind].itertuples()
    return row


def _rightmost(p, b_t, V):
    return max(r.real for r in linear.characteristic_roots(replace(p, b_t=b_t), V, L))


def test_the_linear_end_is_where_the_rightmost_root_crosses_at_the_top_speed(config, design):
    """Up to 0.65 m/s the linear end is the Hopf curve meeting the top speed: the b_t at which
    the rightmost root at V = 0.65 m/s has zero real part (brentq on it), within 1e-6."""
    _, table, *_ = design
    row = _row(table, "linear")
    oracle = brentq(lambda b: _rightmost(config.model, b, TOP), 0.5, 0.8, xtol=1e-12)
    assert row.end_low == "hopf_at_v_max" and row.p_low == pytest.approx(oracle, rel=1e-6)
    assert row.end_high == "window" and row.p_high == 1.2
    # just above it every speed of the window is stable, just below the top speed is not
    speeds = np.linspace(0.3, TOP, 60)
    assert max(_rightmost(config.model, row.p_low * 1.01, V) for V in speeds) < 0
    assert _rightmost(config.model, row.p_low * 0.99, TOP) > 0


def test_the_global_end_is_the_fold_curve_at_the_top_speed_and_the_simulator_agrees(config, design):
    """The global end is the fold-of-cycles curve meeting 0.65 m/s: a section continued at that
    b_t has its fold at 0.65 m/s (within 0.3 %); from a large kick (ψ0 = 0.05 rad) at 0.65 m/s
    the simulator decays 3 % above that b_t and settles on shimmy 3 % below it."""
    _, table, *_ = design
    row = _row(table, "global")
    assert row.end_low == "fold_at_v_max" and row.p_low > _row(table, "linear").p_low + 0.05
    plane = with_plane(config, parameter="b_t", caster_length=L)
    s = continuation_settings(plane, caster_lengths=(row.p_low,))
    branches, _, _ = compute_continuation(plane.model, None, s, hopf_settings(plane), SERIAL)
    folds = branches[branches["kind"] == BranchKind.FOLD]["V"]
    assert folds.sub(TOP).abs().min() < 3e-3 * TOP
    amplitudes = {}
    for factor in (0.97, 1.03):
        run = sim.simulate(replace(config.model, b_t=row.p_low * factor), TOP, L, 60.0, psi0=0.05)
        amplitudes[factor] = sim.late_amplitude(run.t, run.psi)
    assert amplitudes[0.97] > 0.005 and amplitudes[1.03] < 1e-3


def test_up_to_1_6_m_s_both_ends_are_the_tongue_tip(design):
    """Up to 1.6 m/s the tongue's tip (b_t = 0.8708 N m s, the planes test's oracle) bounds
    both: the degenerate Hopf point where the fold curve ends lies just below it. The planes'
    files are current: nothing is computed again."""
    *_, wide, again = design
    for kind in ("linear", "global"):
        row = _row(wide, kind)
        assert row.end_low == "tongue_tip" and row.p_low == pytest.approx(0.87077, abs=1e-4)
    assert all(out.status == "current" for out in again[L].values())


def test_the_design_files(design):
    """The folder holds the last run's table (up to 1.6 m/s) with its settings and units."""
    _, _, paths, wide, _ = design
    assert [p.name for p in paths] == ["design.parquet", "design.png"]
    back, meta = store.read_table(paths[0])
    assert list(back.columns) == ["l", "kind", "p_low", "p_high", "end_low", "end_high", "V_low", "V_high"]
    assert back.equals(wide) and meta["settings"]["v_max"] == 1.6 and meta["settings"]["unit"] == "N m s"
    assert pq.read_schema(paths[0]).field("p_low").metadata[b"unit"] == b"N m s"
    assert (paths[0].parent / "l=0.15" / "domains.parquet").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--parameter", "a"], "'a' cannot be the second axis yet"),
        (["--parameter", "l"], "the caster length is the design's other axis"),
        (["--parameter", "mass", "--p-min", "-1"], "--p-min -1.0: mass must be positive"),
        (["--v-min", "1.0", "--v-max", "0.5"], "--v-max 0.5 must be greater than --v-min 1.0"),
        (["--p-min", "1.0", "--p-max", "0.5"], "--p-max 0.5 must be greater than --p-min 1.0"),
        (["--parameter", "bt"], "'bt' is no parameter"),
    ],
)
def test_a_bad_design_is_refused_before_any_work(args, message, tmp_path):
    out = tmp_path / "o"
    result = CliRunner().invoke(app, ["design", "--config", "configs/paper-damped.toml", "--out", str(out), *args])
    assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output, result.output
    assert not out.exists() or not any(out.iterdir())
