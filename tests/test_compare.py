"""Measurement files and the comparison with the model."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from shimmy_cli import store
from shimmy_cli.cli import app
from shimmy_cli.measurements import read_measurements
from shimmy_cli.stages import compare as cmp

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "data" / "measurements" / "example-simulated.csv"


def protocol_of(path):
    """The treadmill settings and the noise the example file's header records."""
    lines = [ln for ln in path.read_text().splitlines() if ln.startswith("#")]
    settings = json.loads(next(ln for ln in lines if ln.startswith("# Protocol:")).split(":", 1)[1])
    return settings


def test_the_example_file_says_it_is_simulated():
    assert EXAMPLE.read_text().startswith("# SIMULATED DATA, NOT MEASURED.")
    m = read_measurements(EXAMPLE)
    assert len(m) >= 8 and m["l"].nunique() >= 3 and (m["V_onset_std"] > 0).all()


def write(tmp_path, text, name="m.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text, message",
    [
        ("l,V_onset\n0.15,0.6\n", "lacks the column(s) V_decay"),
        ("l,V_onset,V_decay\n0.15,fast,0.5\n", "column V_onset is not a number in row(s) 1 (e.g. 'fast')"),
        ("l,V_onset,V_decay\n0.15,0.6,0.5\n0.2,0.7,\n", "column V_decay is not a number in row(s) 2"),
        ("l,V_onset,V_decay\n-0.15,0.6,0.5\n", "column l must be finite and not negative; row(s) 1"),
        ("l,V_onset,V_decay\n0.15,0.6,0.5\n0.2,0.6,0.7\n0.25,0.5,0.9\n", "V_decay > V_onset in row(s) 2, 3"),
        ("l,V_onset,V_decay\n", "has no rows"),
        ("", "is empty"),
        ("l,V_onset,V_decay,V_onset_std\n0.15,0.6,0.5,-0.01\n", "column V_onset_std must be finite and not negative"),
    ],
)
def test_malformed_measurement_files_exit_2_naming_the_problem(tmp_path, damped, text, message):
    path = write(tmp_path, text)
    out = tmp_path / "out"
    result = CliRunner().invoke(
        app, ["compare-measurements", "--config", str(damped.path), "--measurements", str(path), "--out", str(out)]
    )
    assert result.exit_code == 2, result.output
    assert message in result.output and "Traceback" not in result.output
    assert not out.exists()


def test_other_bad_measurement_arguments(tmp_path, damped):
    base = ["compare-measurements", "--config", str(damped.path), "--out", str(tmp_path / "o")]
    for args, message in [
        (["--measurements", str(tmp_path / "none.csv")], "does not exist"),
        (["--measurements", str(write(tmp_path, "x", "m.txt"))], "must be .csv or .parquet"),
        (["--measurements", str(EXAMPLE), "--speed-unit", "mph"], "--speed-unit 'mph' must be one of ms, kmh"),
    ]:
        result = CliRunner().invoke(app, base + args)
        assert result.exit_code == 2 and message in result.output, result.output


def test_decay_speed_is_the_lower_end_of_the_stable_cycles_at_the_onset():
    b = pd.DataFrame(
        dict(
            branch_id=[0] * 5 + [1] * 2,
            V=[0.65, 0.62, 0.60, 0.63, 0.8, 0.9, 1.0],
            kind=["hopf", "regular", "fold", "regular", "hopf", "hopf", "regular"],
        )
    )
    stable = np.array([False, False, False, True, True, True, True])
    intervals = cmp.stable_intervals(b, stable)
    assert intervals == [(0.60, 0.8), (0.9, 1.0)]
    assert cmp.decay_speed(intervals, 0.65) == 0.60  # subcritical onset: bistable band below it
    assert cmp.decay_speed(intervals, 0.895) == 0.895  # supercritical: cycles born just above
    assert np.isnan(cmp.decay_speed(intervals, 1.2))


@pytest.fixture(scope="module")
def comparisons(tmp_path_factory, damped):
    """The example set compared in m/s, and the same file converted to km/h."""
    tmp = tmp_path_factory.mktemp("compare")
    with pytest.MonkeyPatch.context() as mp:  # its own cache (the autouse one is per test)
        mp.setenv("SHIMMY_CACHE_DIR", str(tmp / "cache"))
        return _compare_both(tmp, damped)


def _compare_both(tmp, damped):
    kmh = pd.read_csv(EXAMPLE, comment="#")
    for col in ("V_onset", "V_decay", "V_onset_std", "V_decay_std"):
        kmh[col] = kmh[col] * 3.6
    kmh_file = tmp / "example-kmh.parquet"
    kmh.to_parquet(kmh_file)
    # a small chart and one section of our own: the measured lengths it lacks (0.12, 0.18,
    # 0.21 m) are computed beside it by the compare stage
    config = tmp / "paper-damped.toml"
    config.write_text(
        "[model]\n"
        + "".join(f"{k} = {v!r}\n" for k, v in damped.model.as_dict().items())
        + "\n[chart]\nn_v = 40\nn_l = 7\nl_min = 0.1\nl_max = 0.25\n"
        "\n[continuation]\ncaster_lengths = [0.15]\n"
    )
    results = {}
    for name, path, unit in (("ms", EXAMPLE, "ms"), ("kmh", kmh_file, "kmh"), ("kmh_as_ms", kmh_file, "ms")):
        out = tmp / name
        args = ["compare-measurements", "--config", str(config), "--measurements", str(path), "--out", str(out), "--quiet"]
        result = CliRunner().invoke(app, args + ["--speed-unit", unit])
        assert result.exit_code == 0, result.output
        results[name] = (store.read_table(out / "comparison.parquet")[0], result.output, out)
    return results


def test_comparison_recovers_the_model_speeds_within_the_added_noise(comparisons):
    """Every simulated measurement lies within 3 σ of the model's speed, σ the noise added,
    plus the protocol's own resolution: the onset is detected at or up to one speed step above
    the boundary; the decay at or below the fold, up to three steps below it where a shimmy
    just under the fold dies away over minutes (slow passage past the saddle-node, l = 0.12 m)."""
    table, output, out = comparisons["ms"]
    s = protocol_of(EXAMPLE)
    m = read_measurements(EXAMPLE)
    sigma, step = m["V_onset_std"].to_numpy(), s["v_step"]
    assert list(table.columns) == cmp.COLUMNS
    assert (table["dV_onset"] <= 3 * sigma + step).all() and (table["dV_onset"] >= -3 * sigma).all(), table
    assert (table["dV_decay"] <= 3 * sigma).all() and (table["dV_decay"] >= -3 * sigma - 3 * step).all(), table
    assert abs(table["dV_onset"].mean()) < step + sigma.mean() and abs(table["dV_decay"].mean()) < 2 * step + sigma.mean()
    assert "bias" in output and "RMS" in output and "bistable band" in output
    assert (out / "comparison.png").is_file()


def test_kmh_input_gives_the_same_result(comparisons):
    a, b = comparisons["ms"][0], comparisons["kmh"][0]
    num = [c for c in cmp.COLUMNS if c not in ("run", "inside_band")]
    np.testing.assert_allclose(a[num].to_numpy(float), b[num].to_numpy(float), rtol=1e-12, atol=1e-12)
    assert (a["inside_band"] == b["inside_band"]).all()


def test_kmh_read_as_ms_is_warned_about(comparisons):
    """The km/h file compared as m/s: its speeds are 3.6 times the model's and beyond its
    window, and the command says so (naming --speed-unit kmh); the right units do not warn."""
    _, output, _ = comparisons["kmh_as_ms"]
    assert "are they in km/h? Give --speed-unit kmh" in output
    assert "measured speeds lie outside the model's speed window" in output
    for name in ("ms", "kmh"):
        assert "warning: the measured speeds are" not in comparisons[name][1]


def test_the_comparison_axes_hold_every_measured_point():
    import matplotlib.pyplot as plt

    from shimmy_cli.plotting import _hold_points

    fig, ax = plt.subplots()
    ax.set_xlim(0.3, 1.6)
    _hold_points(ax, np.array([[0.5, 0.9], [1.0, np.nan]]))
    assert ax.get_xlim() == (0.3, 1.6)  # inside already: unchanged
    _hold_points(ax, np.array([[2.5, 4.3], [0.2, 3.1]]))
    lo, hi = ax.get_xlim()
    assert lo < 0.2 and hi > 4.3
    plt.close(fig)


def test_several_models_against_the_same_measurements(tmp_path, damped):
    """--also: a second model (the damper changed) compared with the same file in its own
    subfolder; comparison_models.parquet holds each model's bias and RMS, equal to those of its
    own comparison table; a config name given twice, or a model without limit cycles, is refused
    before any work."""
    rows = pd.read_csv(EXAMPLE, comment="#")
    measured = tmp_path / "at-0.15.csv"
    rows[np.isclose(rows["l"], 0.15)].to_csv(measured, index=False)
    model = "".join(f"{k} = {v!r}\n" for k, v in damped.model.as_dict().items() if k != "b_t")
    tables = "\n[chart]\nn_v = 30\nn_l = 5\nl_min = 0.1\nl_max = 0.2\n\n[continuation]\ncaster_lengths = [0.15]\n"
    configs = []
    for name, b_t in (("brush", 0.61), ("stiffer-damper", 0.7)):
        configs.append(tmp_path / f"{name}.toml")
        configs[-1].write_text(f"[model]\n{model}b_t = {b_t}\n{tables}")
    out = tmp_path / "out"
    args = ["compare-measurements", "--config", str(configs[0]), "--measurements", str(measured), "--out", str(out)]
    result = CliRunner().invoke(app, [*args, "--also", str(configs[1]), "--quiet"])
    assert result.exit_code == 0, result.output
    summary, _ = store.read_table(out / "comparison_models.parquet")
    assert list(summary["model"]) == ["brush", "stiffer-damper"] and (out / "comparison_models.png").is_file()
    for folder, row in zip((out, out / "stiffer-damper"), summary.itertuples(), strict=True):
        own, _ = store.read_table(folder / "comparison.parquet")
        assert row.onset_bias == pytest.approx(own["dV_onset"].mean())
        assert row.decay_rms == pytest.approx(np.sqrt(np.mean(own["dV_decay"] ** 2)))
    # more damping raises the onset: the second model's onset bias is the lower
    assert summary["onset_bias"].iloc[1] < summary["onset_bias"].iloc[0]
    again = tmp_path / "again"
    result = CliRunner().invoke(app, [*args[:-2], "--out", str(again), "--also", str(configs[0])])
    assert result.exit_code == 2 and "already compared" in result.output and not again.exists()
    # a model without limit cycles (the glued string) is refused before the first model runs
    glued = ROOT / "configs" / "paper-damped-string.toml"
    result = CliRunner().invoke(app, [*args[:-2], "--out", str(again), "--also", str(glued)])
    assert result.exit_code == 2 and "no sliding model" in result.output and not again.exists()
