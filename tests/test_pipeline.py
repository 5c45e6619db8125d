"""Study pipelines (`shimmy run`)."""

from pathlib import Path

import pytest
from typer.testing import CliRunner

from shimmy_cli.cli import app

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "pipelines").glob("*.toml")))
def test_the_shipped_pipelines_load(name, monkeypatch):
    monkeypatch.chdir(ROOT)
    result = CliRunner().invoke(app, ["run", f"pipelines/{name}", "--dry-run"])
    assert result.exit_code == 0, result.output
    assert "shimmy chart --config configs/paper-damped.toml" in result.output


def test_a_pipeline_runs_its_steps_in_order(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "kick.parquet"
    spec = tmp_path / "p.toml"
    spec.write_text(
        'name = "tiny"\n[[step]]\ncommand = "simulate"\nconfigs = ["paper-damped"]\n'
        f'options = {{ speed = 0.7, caster-length = 0.15, psi0 = 0.01, t-end = 0.5, out = "{out}" }}\n'
    )
    result = CliRunner().invoke(app, ["run", str(spec), "--quiet"])
    assert result.exit_code == 0, result.output
    assert "[tiny 1/1] shimmy simulate --config configs/paper-damped.toml --speed 0.7" in result.output
    assert out.is_file()


@pytest.mark.parametrize(
    "text, message",
    [
        ('[[step]]\ncommand = "dance"\n', "command 'dance' is not a shimmy command"),
        ('[[step]]\ncommand = "chart"\nconfigs = ["nowhere"]\n', "config 'nowhere' not found"),
        ('[[step]]\ncommand = "chart"\nwhen = 1\n', "unknown key when"),
        ('name = "x"\n', "has no [[step]] tables"),
        ("[[step\n", "is not valid TOML"),
        (
            '[[step]]\ncommand = "simulate"\nconfigs = ["paper-damped"]\noptions = { speed = 0.7 }\n',
            "Missing option '--caster-length'",
        ),
    ],
)
def test_bad_pipelines_exit_2(tmp_path, monkeypatch, text, message):
    monkeypatch.chdir(ROOT)
    spec = tmp_path / "bad.toml"
    spec.write_text(text)
    result = CliRunner().invoke(app, ["run", str(spec)])
    assert result.exit_code == 2 and message in result.output, result.output


def test_figures_of_a_step_are_drawn_while_the_next_computes_and_the_latest_wins(tmp_path, monkeypatch):
    """`shimmy run` hands each step's figures to one background thread and waits for them at
    the end; a stage recomputed by a later step in the same folder ends with the later figure
    (drawn after its tables), and every figure is listed."""
    monkeypatch.chdir(ROOT)
    out = tmp_path / "out"
    spec = tmp_path / "p.toml"
    step = '[[step]]\ncommand = "chart"\nconfigs = ["paper-damped"]\noptions = {{ n-v = {n}, n-l = 4, out = "{out}" }}\n'
    spec.write_text('name = "two"\n' + step.format(n=8, out=out) + step.format(n=10, out=out))
    result = CliRunner().invoke(app, ["run", str(spec)])
    assert result.exit_code == 0, result.output
    assert result.output.index("[two 2/2]") < result.output.index("[two] figures:")
    assert f"wrote {out / 'chart.png'}" in result.output.split("[two] figures:")[1]
    from shimmy_cli import store

    chart, meta = store.read_table(out / "chart.parquet")
    assert len(chart) == 10 * 4 and meta["settings"]["n_v"] == 10
    assert (out / "chart.png").stat().st_mtime_ns >= (out / "chart.parquet").stat().st_mtime_ns
