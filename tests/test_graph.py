"""The stage graph: content-hash provenance, staleness, --no-upstream, nothing recomputed twice."""

import shutil
from datetime import datetime

import pytest
from typer.testing import CliRunner

from shimmy_cli import provenance, store
from shimmy_cli.analysis import branches as cstage
from shimmy_cli.analysis import labels as lstage
from shimmy_cli.cli import app
from shimmy_cli.config import load_config
from shimmy_cli.executor import SERIAL, Executor
from shimmy_cli.stages import chart as chart_stage
from shimmy_cli.stages import floquet as fstage
from shimmy_cli.stages import graph, registry
from shimmy_cli.stages.base import Stage

STAGES = ["chart", "hopf", "continue", "floquet", "label", "compare"]
# A small study: a coarse chart round l = 0.15 m, one short section, labels without simulation.
TABLES = {
    "chart": "v_min = 0.5\nv_max = 0.9\nn_v = 12\nl_min = 0.14\nl_max = 0.16\nn_l = 3\n",
    "hopf": "tips_per_patch = 100\n",
    "continuation": "caster_lengths = [0.15]\nmax_points = 6\n",
    "labels": "sample = 0\nn_v = 50\n",
}
MEASURED = "l,V_onset,V_decay\n0.15,0.66,0.59\n"


def write_config(path, model_text, tables):
    path.write_text(model_text + "".join(f"\n[{name}]\n{body}" for name, body in tables.items()))
    return path


@pytest.fixture(scope="module")
def study(tmp_path_factory, damped):
    """A folder with every stage of the small study computed, and its config and cache."""
    tmp = tmp_path_factory.mktemp("graph")
    model_text = "[model]\n" + "".join(f"{k} = {v!r}\n" for k, v in damped.model.as_dict().items())
    config = write_config(tmp / "small.toml", model_text, TABLES)
    measured = tmp / "measured.csv"
    measured.write_text(MEASURED)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SHIMMY_CACHE_DIR", str(tmp / "cache"))
        out = registry.ensure("compare", load_config(config), tmp / "out", SERIAL, overrides=dict(measurements=str(measured)))
    assert out.status == "computed"
    return dict(tmp=tmp, model_text=model_text, out=tmp / "out", measured=measured, cache=tmp / "cache")


def _copy(study, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(study["out"], out)
    return out


@pytest.mark.parametrize(
    "edit, stale",
    [
        ({}, []),
        ({"model": ("b_t = 0.61", "b_t = 0.62")}, STAGES),
        ({"chart": "v_min = 0.5\nv_max = 0.9\nn_v = 13\nl_min = 0.14\nl_max = 0.16\nn_l = 3\n"}, STAGES),
        ({"hopf": "tips_per_patch = 120\n"}, STAGES[1:]),
        ({"continuation": "caster_lengths = [0.15]\nmax_points = 7\n"}, STAGES[2:]),
        ({"labels": "sample = 0\nn_v = 60\n"}, ["label", "compare"]),
        ({"measurements": "l,V_onset,V_decay\n0.15,0.67,0.59\n"}, ["compare"]),
    ],
)
def test_editing_a_table_makes_exactly_the_downstream_stages_stale(study, tmp_path, edit, stale):
    model_text = study["model_text"]
    if "model" in edit:
        old, new = edit["model"]
        assert old in model_text
        model_text = model_text.replace(old, new)
    tables = {k: edit.get(k, v) for k, v in TABLES.items()}
    config = load_config(write_config(tmp_path / "small.toml", model_text, tables))
    measured = tmp_path / "measured.csv"
    measured.write_text(edit.get("measurements", MEASURED))
    plan = registry.plan("compare", config, study["out"], dict(measurements=str(measured)))
    assert sorted(plan) == sorted(STAGES)
    assert sorted(k for k, v in plan.items() if v != "current") == sorted(stale), plan
    assert all(v.startswith("stale: ") for k, v in plan.items() if k in stale)


def test_the_reason_names_the_changed_setting(study, tmp_path):
    tables = dict(TABLES, hopf="tips_per_patch = 120\n")
    config = load_config(write_config(tmp_path / "small.toml", study["model_text"], tables))
    plan = registry.plan("label", config, study["out"])
    assert plan["hopf"] == "stale: hopf setting tips_per_patch changed (100 -> 120)"
    assert plan["continue"] == "stale: its input hopf changed" and plan["chart"] == "current"


def test_two_continuations_in_the_same_second_are_told_apart(study, tmp_path, monkeypatch):
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(study["cache"]))
    out = _copy(study, tmp_path)
    config = load_config(study["tmp"] / "small.toml")

    class Frozen(datetime):  # both written at the same instant
        @classmethod
        def now(cls, tz=None):
            return datetime(2026, 12, 14, 12, 0, 0, tzinfo=tz)

    monkeypatch.setattr(provenance, "datetime", Frozen)
    first = registry.ensure("continue", config, out, SERIAL, overrides=dict(max_points=4))
    second = registry.ensure("continue", config, out, SERIAL, overrides=dict(max_points=5))
    assert first.meta["created"] == second.meta["created"]
    assert first.input_hash != second.input_hash
    # floquet.parquet was made from the config's continuation (max_points = 6): stale now
    plan = registry.plan("floquet", config, out)
    assert plan["floquet"] == "stale: its input continue changed"


def test_no_upstream_on_a_stale_folder_exits_2_and_writes_nothing(study, tmp_path, monkeypatch):
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(study["cache"]))
    out = _copy(study, tmp_path)
    tables = dict(TABLES, chart=TABLES["chart"].replace("n_v = 12", "n_v = 11"))
    config = write_config(tmp_path / "small.toml", study["model_text"], tables)
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    result = CliRunner().invoke(app, ["label", "--config", str(config), "--out", str(out), "--quiet", "--no-upstream"])
    assert result.exit_code == 2
    assert "chart.parquet is stale: chart setting n_v changed (12 -> 11)" in result.output
    assert "--no-upstream" in result.output and "Traceback" not in result.output
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before


def test_a_mixed_set_of_files_is_stale(study, tmp_path):
    """A table of another run beside this stage's other tables: recomputed, never read."""
    out = _copy(study, tmp_path)
    branches, meta = store.read_table(out / "branches.parquet")
    store.write_table(branches, out / "branches.parquet", meta | {"input_hash": "0" * 20})
    plan = registry.plan("continue", load_config(study["tmp"] / "small.toml"), out)
    assert plan["continue"].startswith("stale: ")


def test_a_second_identical_run_computes_nothing(study, tmp_path, monkeypatch):
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(study["cache"]))

    def must_not_run(*args, **kwargs):
        raise AssertionError("recomputed")

    for module, name in (
        (chart_stage, "compute_chart"),
        (cstage, "continue_section"),
        (fstage, "_section"),
        (lstage, "label_section"),
        (lstage, "_judge"),
    ):
        monkeypatch.setattr(module, name, must_not_run)
    monkeypatch.setattr("shimmy_cli.stages.hopf.hopf_point", must_not_run)
    config = load_config(study["tmp"] / "small.toml")
    overrides = dict(measurements=str(study["measured"]))
    # the same folder: every output is current
    again = registry.ensure("compare", config, _copy(study, tmp_path), SERIAL, overrides=overrides)
    assert again.status == "current"
    # an empty folder: everything comes from the cache
    fresh = registry.ensure("compare", config, tmp_path / "fresh", SERIAL, overrides=overrides)
    assert fresh.status == "cached" and all(fresh.inputs[k].status == "cached" for k in fresh.inputs)
    assert (tmp_path / "fresh" / "floquet.parquet").is_file()


def test_missing_figures_are_drawn_once_each_when_several_targets_share_them(study, tmp_path, monkeypatch):
    """Two targets in one resolution (label, then compare, which reads label): with every
    figure deleted, each stage's figures are drawn once, not once per stage that reads it."""
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(study["cache"]))
    out = _copy(study, tmp_path)
    for f in list(out.glob("*.png")) + list(out.glob("*.pdf")):
        f.unlink()
    saved = []
    real = store.save_figure
    monkeypatch.setattr(store, "save_figure", lambda fig, path, *a, **kw: saved.append(path.name) or real(fig, path, *a, **kw))
    config = load_config(study["tmp"] / "small.toml")
    label, compare = registry.ensure_all(
        [("label", {}), ("compare", dict(measurements=str(study["measured"])))], config, out, SERIAL
    )
    assert label.status == compare.status == "current"
    assert saved and len(saved) == len(set(saved)), saved
    assert {p.stem for p in out.glob("*.png")} == set(saved)


def test_worker_processes_draw_the_same_figures_as_the_thread(study, tmp_path, monkeypatch):
    """With worker processes (jobs = 2) the figures are drawn there, from the tables the
    stages wrote: byte for byte the PNGs the serial run drew on its thread, each reported."""
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(study["cache"]))
    out = _copy(study, tmp_path)
    for f in list(out.glob("*.png")) + list(out.glob("*.pdf")):
        f.unlink()
    config = load_config(study["tmp"] / "small.toml")
    pooled = Executor(jobs=2, progress=False)
    assert pooled.pooled and not SERIAL.pooled
    result = registry.ensure("compare", config, out, pooled, overrides=dict(measurements=str(study["measured"])))
    drawn = sorted(study["out"].glob("*.png"))
    assert len(drawn) >= 6
    for f in drawn:
        assert (out / f.name).read_bytes() == f.read_bytes(), f.name
    reported = [p for o in [result, *result.inputs.values()] for p in o.paths]
    assert all(p.is_file() for p in reported) and (out / "comparison.png") in reported


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_figure_that_fails_to_save_is_reported_from_a_worker_too(study, tmp_path, monkeypatch, jobs):
    """A figure that cannot be written (its PNG's name taken by a folder) raises the saving
    error from ensure, whether it was drawn on the thread (jobs = 1) or by a worker process."""
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(study["cache"]))
    out = _copy(study, tmp_path)
    (out / "chart.png").unlink()
    (out / "chart.png").mkdir()
    config = load_config(study["tmp"] / "small.toml")
    with pytest.raises(OSError):
        registry.ensure("chart", config, out, Executor(jobs=jobs, progress=False))


class _NoSettings:
    def as_dict(self):
        return {}


def _toy_stages(events):
    """Three toy stages: 'toy_slow' (started: its work is begun, then finished when settled),
    'toy_side' (plain) and 'toy_sink', which reads both."""
    import pandas as pd

    def settings(config, **overrides):
        return _NoSettings()

    def start(model, s, inputs, executor):
        events.append("slow begun")

        def finish():
            events.append("slow finished")
            return {"toy_slow": pd.DataFrame({"x": [1.0, 2.0]})}

        return finish

    def side(model, s, inputs, executor):
        events.append("side computed")
        return {"toy_side": pd.DataFrame({"y": [3.0]})}

    def sink(model, s, inputs, executor):
        events.append("sink computed")
        total = inputs["toy_slow"]["toy_slow"]["x"].sum() + inputs["toy_side"]["toy_side"]["y"].sum()
        return {"toy_sink": pd.DataFrame({"z": [total]})}

    return [
        Stage("toy_slow", (), ("toy_slow",), settings, lambda *a: start(*a)(), start=start),
        Stage("toy_side", (), ("toy_side",), settings, side),
        Stage("toy_sink", ("toy_slow", "toy_side"), ("toy_sink",), settings, sink),
    ]


def test_a_started_stage_goes_on_while_the_next_input_is_resolved(study, tmp_path, monkeypatch):
    """A stage with `start` read by another is begun, the reader's next input is resolved,
    and only then is it finished (once, also when it is a target of its own too); the tables
    are the ones its compute gives, written to its file."""
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(tmp_path / "cache"))
    events = []
    toys = {stage.name: stage for stage in _toy_stages(events)}
    config = load_config(study["tmp"] / "small.toml")
    slow, sink = graph.ensure_all(toys, [("toy_slow", {}), ("toy_sink", {})], config, tmp_path / "out", SERIAL, use_cache=False)
    assert events == ["slow begun", "side computed", "slow finished", "sink computed"]
    assert sink["toy_sink"]["z"].tolist() == [6.0] and slow.status == "computed"
    assert store.read_table(tmp_path / "out" / "toy_slow.parquet")[0]["x"].tolist() == [1.0, 2.0]
    events.clear()
    again = graph.ensure(toys, "toy_sink", config, tmp_path / "out", SERIAL)
    assert again.status == "current" and events == []
    # with the cache: computed (started) once, then read from the cache, not started again
    graph.ensure(toys, "toy_sink", config, tmp_path / "first", SERIAL)
    events.clear()
    fresh = graph.ensure(toys, "toy_sink", config, tmp_path / "second", SERIAL)
    assert fresh.inputs["toy_slow"].status == "cached" and events == []
    assert store.read_table(tmp_path / "second" / "toy_slow.parquet")[0]["x"].tolist() == [1.0, 2.0]
