"""`shimmy export`: a stage file as CSV or MATLAB holds the same numbers, its units and its
provenance; bad formats and paths are refused with exit 2."""

import json

import numpy as np
import pandas as pd
import pytest
from scipy.io import loadmat
from typer.testing import CliRunner

from shimmy_cli import store
from shimmy_cli.cli import app
from shimmy_cli.executor import SERIAL
from shimmy_cli.stages import registry


@pytest.fixture
def chart_file(damped, tmp_path):
    grid = dict(v_min=0.5, v_max=1.0, n_v=6, l_min=0.1, l_max=0.2, n_l=3)
    registry.ensure("chart", damped, tmp_path, SERIAL, overrides=grid, figures=False)
    return tmp_path / "chart.parquet"


def test_csv_and_mat_hold_the_table_its_units_and_provenance(chart_file, tmp_path):
    table, meta = store.read_table(chart_file)
    for to in ("csv", "mat"):
        result = CliRunner().invoke(app, ["export", str(chart_file), "--to", to])
        assert result.exit_code == 0, result.output
    text = chart_file.with_suffix(".csv").read_text().splitlines()
    assert "V [m/s]" in text[1] and "l [m]" in text[1]
    assert json.loads(text[2].removeprefix("# provenance: "))["input_hash"] == meta["input_hash"]
    back = pd.read_csv(chart_file.with_suffix(".csv"), comment="#")
    pd.testing.assert_frame_equal(back, table, check_dtype=False)
    mat = loadmat(chart_file.with_suffix(".mat"), simplify_cells=True)
    for column in table.columns:
        assert np.array_equal(np.asarray(mat["data"][column]).ravel(), table[column].to_numpy(), equal_nan=True)
    assert mat["units"]["V"] == "m/s" and json.loads(mat["provenance"])["stage"] == "chart"


@pytest.mark.parametrize(
    "args, message",
    [
        (["--to", "xlsx"], "--to 'xlsx' must be 'csv' or 'mat'"),
        (["--out", "OUT/x.txt"], "must end in .csv"),
        (["--to", "mat", "--out", "OUT/x.csv"], "must end in .mat"),
    ],
)
def test_bad_exports_are_refused(chart_file, tmp_path, args, message):
    args = [a.replace("OUT", str(tmp_path / "o")) for a in args]
    result = CliRunner().invoke(app, ["export", str(chart_file), *args])
    assert result.exit_code == 2 and message in result.output and "Traceback" not in result.output, result.output
    assert not (tmp_path / "o").exists()


def test_a_file_that_is_no_stage_table_is_refused(tmp_path):
    bad = tmp_path / "notes.parquet"
    bad.write_text("not parquet")
    for path in (bad, tmp_path / "missing.parquet"):
        result = CliRunner().invoke(app, ["export", str(path)])
        assert result.exit_code == 2 and "Traceback" not in result.output, result.output
