"""Any model parameter as the second axis: the (V, b_t) plane at a fixed caster length, against
the exact characteristic function evaluated independently (the rightmost root by a global
root search, its sign changes over V, its maximum over V)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.optimize import brentq, minimize_scalar
from typer.testing import CliRunner

from shimmy_cli import store
from shimmy_cli.cli import app
from shimmy_cli.config import load_config, with_plane
from shimmy_cli.executor import SERIAL
from shimmy_cli.model import hopf_curves as hc
from shimmy_cli.model import linear
from shimmy_cli.model.plane import ParameterPlane
from shimmy_cli.stages import registry

L = 0.15  # m


@pytest.fixture(scope="module")
def damped():
    return load_config("configs/paper-damped.toml")


@pytest.fixture(scope="module")
def plane(damped):
    return with_plane(damped, parameter="b_t", caster_length=L)


def _rightmost(base, b_t, V):
    return max(r.real for r in linear.characteristic_roots(replace(base, b_t=b_t), V, L))


def test_the_plane_model_is_the_base_model_at_each_value(damped, plane):
    p = plane.model
    assert isinstance(p, ParameterPlane) and plane.name == "paper-damped-b_t"
    at = replace(damped.model, b_t=0.4)
    lam = 0.3 + 7.0j
    assert p.characteristic(lam, 0.8, 0.4) == at.characteristic(lam, 0.8, L)
    assert p.inertia(0.4) == at.inertia(L) and p.linear_system(0.8, 0.4)[0].tolist() == at.linear_system(0.8, L)[0].tolist()
    phi, b = np.linspace(0.5, 3.0, 4)[:, None], np.array([0.2, 0.4, 0.9])[None, :]
    omega, residual = p.axis_residual(phi, b)
    for j, value in enumerate(b[0]):
        w, r = replace(damped.model, b_t=value).axis_residual(phi[:, 0], L)
        assert np.array_equal(omega[:, j], w) and np.array_equal(residual[:, j], r)


def test_hopf_curves_in_the_damping_plane_cross_where_the_rightmost_root_does(damped, plane):
    """At b_t = 0.3 and 0.61 N m s the curves' crossings are the speeds where the rightmost
    root's real part changes sign (a scan over V, each sign change solved by brentq), within
    1e-4; at the paper's b_t = 0.61 they are also the (V, l) plane's exact crossings at l = L.
    The tongue's tip (largest b_t with an unstable speed) is the b_t where the rightmost
    root's maximum over V is zero, within 1e-4."""
    base = damped.model
    curves = hc.trace_hopf_curves(plane.model, hc.Window(0.5, 1.2, 0.05, 1.5))
    for b_t in (0.3, 0.61):
        found = sorted(V for V, _, _ in hc.crossings_at(plane.model, curves, b_t))
        speeds = np.linspace(0.5, 1.2, 36)
        alpha = np.array([_rightmost(base, b_t, V) for V in speeds])
        flips = np.flatnonzero(np.sign(alpha[:-1]) != np.sign(alpha[1:]))
        expected = [brentq(lambda V, b=b_t: _rightmost(base, b, V), speeds[i], speeds[i + 1], xtol=1e-12) for i in flips]
        assert len(expected) == 2 and found == pytest.approx(expected, rel=1e-4)
    in_vl = [V for V, _ in linear.exact_boundaries(base, L, 0.5, 1.2)]
    at_paper = sorted(V for V, _, _ in hc.crossings_at(plane.model, curves, 0.61))
    assert at_paper == pytest.approx(in_vl, rel=1e-8)

    tips = [t for t in hc.tongue_tips(plane.model, curves) if t["kind"] == "max"]

    def peak(b_t):
        r = minimize_scalar(lambda V: -_rightmost(base, b_t, V), bounds=(0.6, 0.85), method="bounded", options=dict(xatol=1e-8))
        return -r.fun

    tip = brentq(peak, 0.75, 1.0, xtol=1e-10)
    assert len(tips) == 1 and tips[0]["l"] == pytest.approx(tip, rel=1e-4)


def test_the_plane_through_the_stages_and_its_files(plane, tmp_path, monkeypatch):
    """chart → curves in (V, b_t): the files name the second axis b_t (with its unit) beside
    the fixed caster length l; read back, the stages see their own tables again."""
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(tmp_path / "cache"))
    grid = dict(v_min=0.5, v_max=1.2, n_v=15, l_min=0.3, l_max=1.2, n_l=10)
    chart = registry.ensure("chart", plane, tmp_path, SERIAL, overrides=grid)
    flags = chart["chart"]
    assert set(flags["l"].round(6)) == set(np.round(np.linspace(0.3, 1.2, 10), 6))
    assert not flags[flags["l"] > 0.9]["stable"].eq(False).any() and not flags["stable"].all()
    schema = pq.read_schema(tmp_path / "chart.parquet")
    assert schema.names[:3] == ["V", "b_t", "l"] and schema.field("b_t").metadata[b"unit"] == b"N m s"
    assert (pq.read_table(tmp_path / "chart.parquet").column("l").to_numpy() == L).all()
    curves = registry.ensure("curves", plane, tmp_path, SERIAL)["hopf_curves"]
    assert curves["l"].max() == pytest.approx(0.8708, abs=2e-4)  # the tongue's tip in b_t
    again = registry.ensure("chart", plane, tmp_path, SERIAL, overrides=grid)
    assert again.status == "current" and again["chart"].equals(flags)
    assert meta_plane(again) == ("b_t", "N m s", L)


def meta_plane(out):
    m = out.meta["model"]
    return m["plane"], m["plane_unit"], m["plane_caster_length"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--parameter", "bt", "--caster-length", "0.15"], "'bt' is no parameter of the brush model"),
        (["--parameter", "b_t"], "needs a caster length to fix"),
        (["--parameter", "mass", "--caster-length", "0.15", "--p-min", "-1", "--p-max", "3"], "mass must be positive"),
        (["--parameter", "a", "--caster-length", "0.15"], "'a' cannot be the second axis yet"),
        (["--parameter", "Fz", "--caster-length", "0.15"], "it enters only the nonlinear part"),
        (["--parameter", "b_t", "--caster-length", "0.15", "--p-min", "0"], "--p-min 0.0: b_t must be positive"),
        (["--caster-length", "0.15"], "a caster length is given only with a parameter other than l"),
    ],
)
def test_a_bad_plane_is_refused_before_any_work(args, message, tmp_path):
    result = CliRunner().invoke(app, ["chart", "--config", "configs/paper-damped.toml", "--out", str(tmp_path / "o"), *args])
    assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_a_config_table_declares_the_plane(tmp_path):
    text = Path("configs/paper-damped.toml").read_text()
    path = tmp_path / "trolley.toml"
    path.write_text(text + '\n[plane]\nparameter = "k"\ncaster_length = 0.1\n')
    config = load_config(path)
    assert config.name == "trolley-k" and config.model.parameter == "k" and config.model.caster_length == 0.1


def test_the_fold_curve_in_the_damping_plane_crosses_the_papers_damping_at_its_fold(damped, plane):
    """The fold-of-cycles curve traced in (V, b_t) from a section at b_t = 0.5 N m s (not the
    paper's) crosses b_t = 0.61 at the speed of the (V, l) plane's section fold at l = 0.15 m
    (the paper's config, continued in V without any plane) within 0.1 %."""
    from shimmy_cli.analysis.branches import BranchKind, compute_continuation
    from shimmy_cli.analysis.fold_curves import compute_fold_curves
    from shimmy_cli.config import continuation_settings, fold_curve_settings, hopf_settings

    hs = hopf_settings(damped)
    direct = continuation_settings(damped, caster_lengths=(L,))
    branches, _, _ = compute_continuation(damped.model, None, direct, hs, SERIAL)
    (V_fold,) = branches[branches["kind"] == BranchKind.FOLD]["V"]
    s = continuation_settings(plane, caster_lengths=(0.5,), l_min=0.3, l_max=0.8)
    in_plane, orbits, _ = compute_continuation(plane.model, None, s, hs, SERIAL)
    curves, _ = compute_fold_curves(plane.model, in_plane, orbits, s, fold_curve_settings(plane), SERIAL)
    crossings = []
    for _, c in curves.groupby("curve_id"):
        b, V = c.sort_values("point")[["l", "V"]].to_numpy().T
        for k in np.flatnonzero((b[:-1] - 0.61) * (b[1:] - 0.61) < 0):
            crossings.append(V[k] + (0.61 - b[k]) / (b[k + 1] - b[k]) * (V[k + 1] - V[k]))
    assert len(crossings) == 1 and crossings[0] == pytest.approx(V_fold, rel=1e-3)
    assert curves["l"].min() <= 0.3 + 1e-9 or curves["l"].max() > 0.8  # traced beyond the section both ways


@pytest.mark.parametrize(
    "args, sections, fixed",
    [
        (["--caster-length", "0.15", "--caster-length", "0.2"], [0.15, 0.2], None),
        (["--section", "0.15", "--caster-length", "0.2"], [0.2, 0.15], None),
        (["--parameter", "b_t", "--caster-length", "0.15", "--section", "0.5"], [0.5], 0.15),
    ],
)
def test_continue_takes_sections_in_either_plane(args, sections, fixed, tmp_path, monkeypatch):
    """--caster-length names sections in (V, l) (as --section), the fixed caster length in a
    parameter plane; what the command would compute is read off the stage call."""
    seen = {}

    def stages(run, targets, also=()):
        seen["model"], seen["overrides"] = run.config.model, targets[0][1]
        raise KeyboardInterrupt

    monkeypatch.setattr("shimmy_cli.options.Run.stages", stages)
    result = CliRunner().invoke(app, ["continue", "--config", "configs/paper-damped.toml", "--out", str(tmp_path), *args])
    assert result.exit_code == 130, result.output
    assert list(seen["overrides"]["caster_lengths"]) == sections
    assert (getattr(seen["model"], "caster_length", None)) == fixed


@pytest.mark.parametrize(
    "args, message",
    [
        (["--parameter", "b_t", "--caster-length", "0.15", "--caster-length", "0.2"], "fixes one caster length"),
        (["--parameter", "b_t", "--caster-length", "0.15", "--section", "-0.5"], "--section -0.5: b_t must be positive"),
        (["--parameter", "b_t", "--caster-length", "0.15", "--p-min", "0"], "--p-min 0.0: b_t must be positive"),
    ],
)
def test_bad_sections_of_a_plane_are_refused(args, message, tmp_path):
    result = CliRunner().invoke(app, ["continue", "--config", "configs/paper-damped.toml", "--out", str(tmp_path / "o"), *args])
    assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output, result.output


def test_commands_with_physical_caster_lengths_ignore_a_plane_table(tmp_path):
    """simulate, treadmill, compare-measurements and design read --caster-length as a caster
    length even where the config's [plane] table names another parameter."""
    text = Path("configs/paper-damped.toml").read_text()
    path = tmp_path / "trolley.toml"
    path.write_text(text + '\n[plane]\nparameter = "b_t"\ncaster_length = 0.1\n')
    out = tmp_path / "run.parquet"
    args = ["simulate", "--config", str(path), "--speed", "0.62", "--caster-length", "0.15", "--psi0", "0.05"]
    result = CliRunner().invoke(app, [*args, "--t-end", "1", "--out", str(out), "--quiet"])
    assert result.exit_code == 0, result.output
    assert "simulate trolley:" in result.output
    model = store.read_table(out)[1]["model"]
    assert "plane" not in model and model["b_t"] == 0.61
