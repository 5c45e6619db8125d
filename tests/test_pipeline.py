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
