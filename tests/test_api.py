"""The Python API (shimmy_cli.api), shimmy --version and shimmy info."""

import pyarrow.parquet as pq
import pytest
from oracles import count_unstable_roots
from typer.testing import CliRunner

from shimmy_cli import __version__
from shimmy_cli.cli import app

CONFIG = "configs/paper-damped.toml"
SMALL = dict(v_min=0.5, v_max=0.9, n_v=9, l_min=0.14, l_max=0.16, n_l=3)


def test_a_stage_runs_from_a_script(tmp_path, monkeypatch):
    """run_stage gives the stage's tables, metadata and files; its stability flags are the
    winding-number count of the closed-form D (an oracle sharing no code with the chart)."""
    from shimmy_cli.api import STAGES, load_config, run_stage

    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(tmp_path / "cache"))
    config = load_config(CONFIG)
    result = run_stage("chart", config, out=tmp_path / "out", **SMALL)
    assert "chart" in STAGES and result.status == "computed"
    chart = result.tables["chart"]
    assert len(chart) == 27 and set(result.tables) == {"chart", "boundaries"}
    for row in chart.itertuples():
        assert row.stable == (count_unstable_roots(config.model, row.V, row.l) == 0), (row.V, row.l)
    assert result.metadata["settings"]["n_v"] == 9 and result.metadata["stage"] == "chart"
    assert {f.name for f in result.files} == {"chart.parquet", "boundaries.parquet", "chart.png"}
    # a second run reads the folder's current files (drawing a format asked for that it
    # lacks); without a folder nothing is left behind
    again = run_stage("chart", CONFIG, out=tmp_path / "out", figures=("png", "pdf"), **SMALL)
    assert again.status == "current" and {f.name for f in again.files} >= {"chart.png", "chart.pdf"}
    assert (tmp_path / "out" / "chart.pdf").read_bytes().startswith(b"%PDF")
    with pytest.raises(ValueError, match="'jpg'"):
        run_stage("chart", CONFIG, out=tmp_path / "out", figures=("jpg",), **SMALL)
    bare = run_stage("chart", config, figures=False, **SMALL)
    assert bare.files == [] and bare.tables["chart"].equals(chart)
    # a downstream stage runs its upstream stages in the same folder
    hopf = run_stage("hopf", config, out=tmp_path / "out", tips_per_patch=60)
    assert len(hopf.tables["hopf"]) == len(result.tables["boundaries"])


@pytest.mark.parametrize(
    "name, settings, named",
    [
        ("chart", dict(n_vv=3), "n_vv"),
        ("chart", dict(n_v=1), "n_v=1"),
        ("chart", dict(method="slow"), "method='slow'"),
        ("hopf", dict(n_v=10), "n_v"),  # a setting of another stage
        ("charts", {}, "charts"),
    ],
)
def test_a_wrong_stage_or_setting_raises_a_value_error_naming_it(name, settings, named):
    from shimmy_cli.api import run_stage

    with pytest.raises(ValueError, match=named) as error:
        run_stage(name, CONFIG, **settings)
    assert not isinstance(error.value, KeyError)


def test_version_and_info(tmp_path, monkeypatch):
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(tmp_path / "cache"))
    runner = CliRunner()
    done = runner.invoke(app, ["--version"])
    assert done.exit_code == 0 and done.output.strip() == f"shimmy {__version__}"
    out = tmp_path / "out"
    args = ["chart", "--config", CONFIG, "--out", str(out), "--quiet", "--jobs", "1"]
    args += [x for k, v in SMALL.items() for x in (f"--{k.replace('_', '-')}", str(v))]
    assert runner.invoke(app, args).exit_code == 0
    schema = pq.read_schema(out / "boundaries.parquet")
    assert schema.field("V").metadata[b"unit"] == b"m/s" and schema.field("omega").metadata[b"unit"] == b"rad/s"
    shown = runner.invoke(app, ["info", str(out / "boundaries.parquet")])
    assert shown.exit_code == 0
    assert "V_exact" in shown.output and "m/s" in shown.output and "stage chart" in shown.output
    assert f"shimmy {__version__}" in shown.output
    missing = runner.invoke(app, ["info", str(tmp_path / "none.parquet")])
    assert missing.exit_code == 2 and "does not exist" in missing.output
    (tmp_path / "text.parquet").write_text("not parquet")
    broken = runner.invoke(app, ["info", str(tmp_path / "text.parquet")])
    assert broken.exit_code == 2 and "not a Parquet file" in broken.output
