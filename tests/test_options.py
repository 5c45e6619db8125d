"""Settings declared once: every stage setting has its help, unit and bounds in one place, and
the command-line options, their --help and the refusals come from there."""

from dataclasses import fields

import pytest
from typer.testing import CliRunner

from shimmy_cli.cli import app
from shimmy_cli.config import SETTINGS, option_name

COMMANDS = {
    "chart": ("chart",),
    "hopf": ("hopf",),
    "curves": ("curves", "fold_curves"),
    "continue": ("continuation",),
    "floquet": ("floquet",),
    "label": ("labels",),
    "compare-measurements": ("compare",),
    "treadmill": ("treadmill",),
}


def test_every_setting_is_declared_with_its_help():
    for table, (cls, _) in SETTINGS.items():
        for f in fields(cls):
            assert f.metadata.get("help", "").strip(), f"[{table}] {f.name} has no help"


@pytest.mark.parametrize("command, tables", COMMANDS.items())
def test_each_command_offers_every_setting_of_its_tables(command, tables):
    shown = CliRunner().invoke(app, [command, "--help"], terminal_width=200)
    assert shown.exit_code == 0
    for table in tables:
        for f in fields(SETTINGS[table][0]):
            assert option_name(f) in shown.output, (command, f.name)
            if f.metadata.get("unit"):
                assert f"[{f.metadata['unit']}]" in shown.output, (command, f.name)
    for common in ("--config", "--out", "--jobs", "--no-cache", "--quiet"):
        assert common in shown.output
    assert "--backend" in shown.output and "--scheduler" in shown.output


def test_a_refusal_names_what_the_user_typed(tmp_path):
    """The option as typed on the command line, the table and file from a config, the keyword
    from Python."""
    from shimmy_cli.api import run_stage

    config = tmp_path / "rig.toml"
    config.write_text(open("configs/paper-damped.toml").read().split("[chart]")[0] + "[chart]\nv_max = 0.05\n")
    typed = CliRunner().invoke(app, ["chart", "--config", str(config), "--v-max", "0.2", "--v-min", "0.3"])
    assert typed.exit_code == 2 and "--v-max 0.2 must be greater than --v-min 0.3" in typed.output
    from_file = CliRunner().invoke(app, ["chart", "--config", str(config)])
    assert from_file.exit_code == 2
    assert f"{config}: [chart] v_max = 0.05 must be greater than [chart] v_min = 0.1" in from_file.output
    with pytest.raises(ValueError, match=r"v_max=0\.2 must be greater than v_min=0\.3"):
        run_stage("chart", str(config), v_max=0.2, v_min=0.3)


def test_an_unreachable_scheduler_is_reported_before_any_work(tmp_path):
    out = tmp_path / "out"
    args = ["continue", "--config", "configs/paper-damped.toml", "--out", str(out), "--caster-length", "0.15"]
    result = CliRunner().invoke(app, [*args, "--backend", "dask", "--scheduler", "tcp://127.0.0.1:1"])
    assert result.exit_code == 2 and "cannot reach the dask scheduler at 'tcp://127.0.0.1:1'" in result.output
    assert not out.exists()  # not even the chart was computed
