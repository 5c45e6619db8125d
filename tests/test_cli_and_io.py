"""CLI input validation, atomic writes, metadata and the cache."""

import re
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from shimmy_cli import __version__, store
from shimmy_cli.cli import app
from shimmy_cli.config import chart_settings, load_config
from shimmy_cli.executor import SERIAL, Executor
from shimmy_cli.model import linear
from shimmy_cli.stages import chart as chart_stage
from shimmy_cli.stages.registry import ensure

GOOD_MODEL = dict(mass=5.236, J_C=0.164, lC_over_l=1.0, k=240000.0, Fz=51.3651, mu=1.0, a=0.05, b_t=0.61)
SMALL = ["--v-min", "0.5", "--v-max", "1.0", "--n-v", "6", "--l-min", "0.1", "--l-max", "0.2", "--n-l", "3", "--quiet"]


def write_config(path, model=None, drop=None, extra=""):
    model = dict(GOOD_MODEL if model is None else model)
    if drop:
        model.pop(drop)
    body = "[model]\n" + "".join(f"{k} = {v!r}\n" for k, v in model.items()) + extra
    path.write_text(body)
    return path


@pytest.mark.parametrize(
    "change, options, expected",
    [
        (dict(drop="k"), [], r"missing key \[model\] k"),
        (dict(model={**GOOD_MODEL, "mass": -1.0}), [], r"mass = -1\.0 must be positive"),
        (dict(model={**GOOD_MODEL, "k": 0.0}), [], r"k = 0\.0 must be positive"),
        (dict(model={**GOOD_MODEL, "Fz": -5.0}), [], r"Fz = -5\.0 must be positive"),
        (dict(model={**GOOD_MODEL, "mu": 0.0}), [], r"mu = 0\.0 must be positive"),
        (dict(model={**GOOD_MODEL, "a": -0.05}), [], r"a = -0\.05 must be positive"),
        (dict(model={**GOOD_MODEL, "b_t": -0.1}), [], r"b_t = -0\.1 must not be negative"),
        (dict(model={**GOOD_MODEL, "colour": 1.0}), [], r"unknown key \[model\] colour"),
        (dict(), ["--v-max", "0.4"], r"--v-max 0\.4 must be greater than --v-min 0\.5"),
        (dict(), ["--l-max", "0.05"], r"--l-max 0\.05 must be greater than --l-min 0\.1"),
        (dict(), ["--n-v", "1"], r"--n-v 1: the speed grid needs at least 2 points"),
        (dict(), ["--n-l", "1"], r"--n-l 1: the caster-length grid needs at least 2 points"),
        (dict(), ["--v-min", "0"], r"--v-min 0\.0: towing speed V must be positive"),
        (dict(), ["--v-min", "-1"], r"--v-min -1\.0: towing speed V must be positive"),
        (
            dict(extra="[chart]\nv_min = -2.0\n"),
            ["--v-min", None],
            r"bad\.toml: \[chart\] v_min = -2\.0: towing speed V must be positive",
        ),
    ],
)
def test_bad_input_exits_2_with_message_and_writes_nothing(tmp_path, change, options, expected):
    cfg = write_config(tmp_path / "bad.toml", **change)
    args = list(SMALL)
    for i in range(0, len(options), 2):
        k = args.index(options[i])
        if options[i + 1] is None:
            del args[k : k + 2]
        else:
            args[k + 1] = options[i + 1]
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["chart", "--config", str(cfg), "--out", str(out), *args])
    assert result.exit_code == 2
    assert re.search(expected, result.output), result.output
    assert "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert not out.exists()


def test_missing_config_file(tmp_path):
    result = CliRunner().invoke(app, ["chart", "--config", str(tmp_path / "nope.toml")])
    assert result.exit_code == 2 and "does not exist" in result.output


def test_every_command_has_help():
    import typer

    commands = sorted(typer.main.get_command(app).commands)
    assert {"chart", "hopf", "continue", "floquet", "label", "compare-measurements", "simulate", "treadmill", "run"} <= set(
        commands
    )
    for args in [["--help"]] + [[c, "--help"] for c in commands]:
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 0 and "Usage" in result.output, (args, result.output)
        assert "Traceback" not in result.output


@pytest.mark.parametrize("formats", ["jpg", "png,,pdf", "", "png;pdf"])
def test_bad_figure_formats_exit_2_naming_them(tmp_path, formats):
    cfg = write_config(tmp_path / "rig.toml")
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["chart", "--config", str(cfg), "--out", str(out), *SMALL, "--formats", formats])
    assert result.exit_code == 2 and f"--formats {formats!r}" in result.output and "png, pdf, svg" in result.output
    assert "Traceback" not in result.output and not out.exists()


def test_chart_command_writes_files_with_metadata(tmp_path):
    cfg = write_config(tmp_path / "rig.toml")
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["chart", "--config", str(cfg), "--out", str(out), *SMALL, "--formats", "png,PDF"])
    assert result.exit_code == 0, result.output
    for name in ("chart.parquet", "boundaries.parquet", "chart.png", "chart.pdf"):
        assert (out / name).stat().st_size > 0
    assert (out / "chart.pdf").read_bytes().startswith(b"%PDF")
    df, meta = store.read_table(out / "chart.parquet")
    assert list(df.columns[:6]) == ["V", "l", "spectral_radius", "growth_rate", "frequency", "stable"]
    assert meta["config_hash"] == load_config(cfg).hash
    assert meta["shimmy_version"] == __version__
    assert meta["settings"]["n_v"] == 6 and meta["stage"] == "chart"
    b, _ = store.read_table(out / "boundaries.parquet")
    assert {"l", "V", "omega", "crossing", "curve_id", "V_exact"} <= set(b.columns)
    assert not list(out.glob(".*part"))


def test_config_hash_changes_with_the_model(tmp_path):
    a = load_config(write_config(tmp_path / "a.toml"))
    b = load_config(write_config(tmp_path / "b.toml", model={**GOOD_MODEL, "b_t": 0.6}))
    assert a.hash != b.hash and a.hash == load_config(tmp_path / "a.toml").hash


def test_interrupted_write_leaves_no_file(tmp_path, monkeypatch):
    target = tmp_path / "chart.parquet"

    def broken_write(table, where, **kwargs):
        with open(where, "wb") as fh:
            fh.write(b"PAR1 half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(store.pq, "write_table", broken_write)
    with pytest.raises(KeyboardInterrupt):
        store.write_table(pd.DataFrame({"x": [1.0]}), target, {})
    assert list(tmp_path.iterdir()) == []


def test_interrupted_overwrite_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "t.parquet"
    store.write_table(pd.DataFrame({"x": [1.0]}), target, {"run": 1})

    def broken_write(table, where, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(store.pq, "write_table", broken_write)
    with pytest.raises(OSError):
        store.write_table(pd.DataFrame({"x": [2.0]}), target, {"run": 2})
    df, meta = store.read_table(target)
    assert df["x"].tolist() == [1.0] and meta == {"run": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["t.parquet"]


def test_second_identical_run_is_served_from_cache(tmp_path, monkeypatch, damped):
    settings = chart_settings(damped, v_min=0.5, v_max=1.0, n_v=6, l_min=0.1, l_max=0.2, n_l=3)
    first = ensure("chart", damped, tmp_path / "a", SERIAL, overrides=settings.as_dict())
    assert not first.from_cache

    def must_not_run(*args, **kwargs):
        raise AssertionError("recomputed despite the cache")

    monkeypatch.setattr(linear, "spectral_data", must_not_run)
    second = ensure("chart", damped, tmp_path / "b", SERIAL, overrides=settings.as_dict())
    assert second.from_cache
    pd.testing.assert_frame_equal(first["chart"], second["chart"])
    # --no-cache really recomputes (and so hits the patched function)
    with pytest.raises(AssertionError, match="recomputed"):
        ensure("chart", damped, tmp_path / "c", SERIAL, overrides=settings.as_dict(), use_cache=False)
    # other settings are not served by the cached entry
    with pytest.raises(AssertionError, match="recomputed"):
        ensure("chart", damped, tmp_path / "d", SERIAL, overrides=dict(settings.as_dict(), n_v=7))


def test_parallel_and_serial_results_are_identical(damped):
    settings = chart_settings(damped, v_min=0.4, v_max=1.2, n_v=9, l_min=0.1, l_max=0.3, n_l=4)
    one, b1 = chart_stage.compute_chart(damped.model, settings, SERIAL)
    two, b2 = chart_stage.compute_chart(damped.model, settings, Executor(jobs=2, progress=False))
    pd.testing.assert_frame_equal(one, two)
    pd.testing.assert_frame_equal(b1, b2)


def test_continue_notes_what_its_window_leaves_out(tmp_path):
    """A section with no Hopf point in the speed window (l = 0.04 m, below a: straight rolling
    stable at every speed, by the exact root count) is named with the reason, and the chart's
    unstable points outside the sections' span are noted; sections spanning the chart's
    unstable points draw no such note."""
    from shimmy_cli.analysis.windows import window_notes

    text = Path("configs/paper-damped.toml").read_text().replace("n_v = 200", "n_v = 40").replace("n_l = 150", "n_l = 20")
    (tmp_path / "rig.toml").write_text(text)
    model = load_config(tmp_path / "rig.toml").model
    assert linear.unstable_pair_counts(model, 0.04, [0.3, 1.6]).max() == 0  # the oracle for the reason given
    args = ["continue", "--config", str(tmp_path / "rig.toml"), "--section", "0.04", "--section", "0.15"]
    result = CliRunner().invoke(app, [*args, "--out", str(tmp_path / "o"), "--quiet"])
    assert result.exit_code == 0, result.output
    assert "2 sections, 1 branches" in result.output
    assert "section l = 0.04 m: no Hopf point at 0.3-1.6 m/s (straight rolling stable at every speed there)" in result.output
    assert "outside the sections' span l = 0.04 m to l = 0.15 m" in result.output
    chart = store.read_table(tmp_path / "o" / "chart.parquet")[0]
    branches = store.read_table(tmp_path / "o" / "branches.parquet")[0]
    covered = window_notes(model, [0.0, 0.15, 0.3], branches, chart, (0.3, 1.6))
    assert not any("outside the sections' span" in n for n in covered), covered
