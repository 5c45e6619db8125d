"""Every accepted input gives a right answer, every refused one a clear line (exit 2, no
traceback, nothing written); the cache is checked before it is trusted; Ctrl-C ends cleanly."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from shimmy_cli import cache, store
from shimmy_cli.cli import app
from shimmy_cli.config import load_config
from shimmy_cli.executor import SERIAL
from shimmy_cli.stages import registry

ROOT = Path(__file__).resolve().parents[1]
GOOD_MODEL = dict(mass=5.236, J_C=0.164, lC_over_l=1.0, k=240000.0, Fz=51.3651, mu=1.0, a=0.05, b_t=0.61)
RUN = ["simulate", "--speed", "0.7", "--caster-length", "0.15", "--psi0", "0.01"]
SMALL = ["--v-min", "0.5", "--v-max", "1.0", "--n-v", "6", "--l-min", "0.1", "--l-max", "0.2", "--n-l", "3", "--quiet"]


def config_text(model=None, extra=""):
    model = dict(GOOD_MODEL, **(model or {}))
    return "[model]\n" + "".join(f"{k} = {v!r}\n" for k, v in model.items()) + extra


def refused(result, words):
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output and "np.float64" not in result.output
    for w in words:
        assert w in result.output, result.output
    assert len(result.output.strip().splitlines()) == 1, result.output


@pytest.mark.parametrize(
    "text, words",
    [
        (config_text({"mass": 1e300}), ["mass = 1e+300 is outside"]),
        (config_text({"lC_over_l": 1e300}), ["lC_over_l = 1e+300 is outside"]),
        (config_text({"a": 1e-300}), ["a = 1e-300 is outside"]),
        (config_text({"k": 1e300}), ["k = 1e+300 is outside"]),
        (config_text({"b_t": 1e300}), ["b_t = 1e+300 is outside"]),
        (config_text(extra="\n[charts]\nn_v = 10\n"), ["unknown table [charts]"]),
        (config_text(extra="\n[bogus]\nx = 1\n"), ["unknown table [bogus]"]),
        ("chart = 5\n" + config_text(), ["top-level key chart = 5"]),
        (config_text(extra="\n[chart]\nsteps_per_period = 1e9\n"), ["steps_per_period = 1000000000 must be at most 2000"]),
        (config_text(extra="\n[chart]\nn_v = 10000000\n"), ["n_v = 10000000 must be at most 20000"]),
        # a typo is answered with the key meant, and every config message names the file
        (
            config_text().replace("mass =", "mas ="),
            ["rig.toml: missing key [model] mass; [model] mas is no key (did you mean mass?)"],
        ),
        (config_text({"mass": "8"}), ["rig.toml: [model] mass = '8' is not a finite number"]),
        (config_text({"massa": 1.0}), ["unknown key [model] massa (did you mean mass?)"]),
        (config_text(extra="\n[charts]\nn_v = 10\n"), ["unknown table [charts] (did you mean [chart]?)"]),
        (config_text(extra="\n[chart]\nn_vv = 10\n"), ["rig.toml: [chart] unknown key n_vv (did you mean n_v?)"]),
        (config_text(extra="\n[chart]\nzzz = 10\n"), ["rig.toml: [chart] unknown key zzz (allowed: v_min"]),
    ],
)
def test_bad_configs_are_refused(tmp_path, text, words):
    cfg = tmp_path / "rig.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    refused(CliRunner().invoke(app, ["chart", "--config", str(cfg), "--out", str(out), "--quiet"]), words)
    assert not out.exists()


def test_a_config_that_is_no_regular_file_is_refused_as_such(tmp_path):
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["chart", "--config", os.devnull, "--out", str(out), "--quiet"])
    refused(result, ["is not a regular file"])
    assert not out.exists()


@pytest.mark.parametrize("key, value", [("max_sag", "1e-9"), ("max_gap", "1e-6")])
def test_curve_resolutions_that_would_multiply_the_points_are_refused(tmp_path, key, value):
    cfg = tmp_path / "rig.toml"
    cfg.write_text(config_text(extra=f"\n[curves]\n{key} = {value}\n"))
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["curves", "--config", str(cfg), "--out", str(out), "--quiet"])
    refused(result, [key, "multiplies the points"])
    assert not out.exists()


@pytest.mark.parametrize(
    "args, words",
    [
        (["chart", "--v-max", "1e300"], ["--v-max 1e+300 must be below 100"]),
        (["chart", "--v-min", "1e-9"], ["semi-discretisation steps per delay", "raise v_min"]),
        (["continue", "--caster-length", "inf"], ["--caster-length inf"]),
        (
            ["simulate", "--speed", "0.7", "--caster-length", "0.15", "--psi0", "0.01", "--dt", "100"],
            ["dt = 100.0 s is too coarse"],
        ),
        (
            ["simulate", "--speed", "0.7", "--caster-length", "0.15", "--psi0", "0.01", "--omega0", "1e10"],
            ["omega0 = 10000000000.0 rad/s: a kick of a radian or more"],
        ),
        (["simulate", "--speed", "0.7", "--caster-length", "0.15", "--psi0", "0.01", "--t-end", "1e9"], ["time steps: at most"]),
        (["treadmill", "--caster-length", "inf"], ["--caster-length inf"]),
    ],
)
def test_bad_options_are_refused_before_anything_runs(tmp_path, args, words):
    cfg = tmp_path / "rig.toml"
    cfg.write_text(config_text())
    out = tmp_path / "out"
    where = ["--out", str(out / "x.parquet")] if args[0] == "simulate" else ["--out", str(out)]
    base = SMALL if args[0] == "chart" else ["--quiet"]
    full = [args[0], "--config", str(cfg), *where, *[a for a in base if a not in args], *args[1:]]
    if args[0] == "chart":  # the option given replaces the small grid's
        full = [args[0], "--config", str(cfg), *where, *_replace(SMALL, args[1:])]
    refused(CliRunner().invoke(app, full), words)
    assert not out.exists()


def _replace(base, new):
    base = list(base)
    for i in range(0, len(new), 2):
        base[base.index(new[i]) + 1] = new[i + 1]
    return base


def test_out_must_be_a_writable_folder(tmp_path):
    cfg = tmp_path / "rig.toml"
    cfg.write_text(config_text())
    a_file = tmp_path / "file"
    a_file.write_text("x")
    refused(CliRunner().invoke(app, ["chart", "--config", str(cfg), "--out", str(a_file), *SMALL]), ["is a file, not a folder"])
    below_file = a_file / "sub"
    refused(CliRunner().invoke(app, ["chart", "--config", str(cfg), "--out", str(below_file), *SMALL]), ["cannot be created"])
    refused(CliRunner().invoke(app, ["chart", "--config", str(tmp_path), *SMALL]), ["is a directory"])


@pytest.mark.parametrize(
    "write, words",
    [
        (lambda p: pd.DataFrame(dict(l=[0.15], V_onset=[True], V_decay=[0.5])).to_parquet(p), ["V_onset holds booleans"]),
        (lambda p: p.write_text("l,V_onset,V_decay,V_onset\n0.15,0.6,0.5,0.7\n"), ["column V_onset more than once"]),
        (lambda p: p.write_text("l,V_onset,V_decay\n0.15,0.6,0.5\n0.2,0.7,0.6,0.9\n"), ["line 3: 4 fields"]),
    ],
)
def test_bad_measurement_files_are_refused(tmp_path, write, words):
    path = tmp_path / ("m.parquet" if "booleans" in words[0] else "m.csv")
    write(path)
    out = tmp_path / "out"
    args = ["compare-measurements", "--config", str(ROOT / "configs/paper-damped.toml"), "--measurements", str(path)]
    refused(CliRunner().invoke(app, [*args, "--out", str(out), "--quiet"]), words)
    assert not out.exists()


def test_pipeline_inputs(tmp_path):
    def run(text, *extra):
        path = tmp_path / "p.toml"
        path.write_bytes(text) if isinstance(text, bytes) else path.write_text(text)
        return CliRunner().invoke(app, ["run", str(path), *extra])

    refused(run('[[step]]\ncommand = "chart"\noptions = 5\n'), ["options = 5 must be a table"])
    refused(run("step = [1, 2]\n"), ["step must be [[step]] tables"])
    refused(run(b"\x89PNG\r\n\x1a\n\x00\xff\xfe"), ["not a text (TOML) file"])
    refused(run('[[step]]\ncommand = "chart"\nconfigs = ["../secret"]\n'), ["without '..'"])
    refused(run('[[step]]\ncommand = "chart"\nconfigs = ["/etc/passwd"]\n'), ["relative path"])
    # a typo in a later step is found before the first step runs, also with --dry-run
    text = '[[step]]\ncommand = "chart"\nconfigs = ["paper-damped"]\n\n[[step]]\ncommand = "hopf"\noptions = { amplitud = 1 }\n'
    refused(run(text, "--dry-run"), ["step 2", "No such option"])
    step = '[[step]]\ncommand = "simulate"\nconfigs = ["paper-damped"]\n'
    quoted = run(step + 'options = { speed = 0.7, caster-length = 0.15, psi0 = 0.01, out = "$(touch x).parquet" }\n', "--dry-run")
    assert quoted.exit_code == 0 and "'$(touch x).parquet'" in quoted.output


def test_help_shows_units_and_defaults():
    out = CliRunner().invoke(app, ["chart", "--help"]).output
    assert "[m/s]" in out and "[default: data/results/<config" in out
    out = CliRunner().invoke(app, ["simulate", "--help"]).output
    assert "[rad]" in out and "[rad/s]" in out and "[s]" in out


def test_outputs_respect_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        path = store.write_table(pd.DataFrame({"x": [1.0]}), tmp_path / "t.parquet", {})
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644


def test_leftover_part_files_are_removed_by_the_next_write(tmp_path):
    (tmp_path / ".t.parquet.abc123.part").write_text("killed mid-write")
    store.write_table(pd.DataFrame({"x": [1.0]}), tmp_path / "t.parquet", {})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.parquet"]


def _small_config(tmp_path):
    cfg = tmp_path / "rig.toml"
    cfg.write_text(config_text(extra="\n[chart]\nv_min = 0.5\nv_max = 1.0\nn_v = 6\nl_min = 0.1\nl_max = 0.2\nn_l = 3\n"))
    return load_config(cfg)


def test_a_cache_writable_by_others_is_refused_before_loading(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    cache.mkdir()
    cache.chmod(0o777)
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(cache))
    loaded = []
    monkeypatch.setattr("joblib.memory.MemorizedFunc.__call__", lambda *a, **k: loaded.append(1))
    result = CliRunner().invoke(
        app, ["chart", "--config", str(_small_config(tmp_path).path), "--out", str(tmp_path / "o"), "--quiet"]
    )
    refused(result, ["writable by others", "a cache is code"])
    assert not loaded


def test_a_swapped_cache_entry_is_not_served(tmp_path, monkeypatch):
    """The entry computed for one chart is put where another chart's entry is: recomputed."""
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(tmp_path / "cache"))
    config = _small_config(tmp_path)
    a = registry.ensure("chart", config, tmp_path / "a", SERIAL)
    b = registry.ensure("chart", config, tmp_path / "b", SERIAL, overrides=dict(n_v=7))
    func = store.memory(True).cache(cache._keyed_value, ignore=["compute"])
    dirs = {
        h: Path(func.store_backend.location) / func.func_id / func._get_args_id("chart", h, None)
        for h in (a.input_hash, b.input_hash)
    }
    (dirs[b.input_hash] / "output.pkl").write_bytes((dirs[a.input_hash] / "output.pkl").read_bytes())
    value, hit = cache.cached_compute("chart", b.input_hash, lambda: "recomputed")
    assert value == "recomputed" and not hit


# the command as run in-process (loky starts the workers) and as the console script runs it
# (`launch`: the workers forked from a server that ends with the main process)
ENTRIES = pytest.mark.parametrize("entry", ["shimmy_cli.cli", "shimmy_cli.launch"])
# processes of the command's group once its two workers run: the parent and loky's resource
# tracker; with `launch` also the fork server and multiprocessing's resource tracker
STARTED = {"shimmy_cli.cli": 4, "shimmy_cli.launch": 6}
# of those, the processes with numpy loaded once the workers work: the parent and both workers
# (with `launch` also the fork server). A spawned worker loads numpy with its first task, after
# its initializer has made it die with its parent: killing it before that (a loaded machine
# starts workers slowly) would test nothing but the race.
WORKING = {"shimmy_cli.cli": 3, "shimmy_cli.launch": 4}


def _with_numpy(pid) -> bool:
    try:
        return "_multiarray_umath" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def _wait_for_workers(proc, entry):
    deadline = time.time() + 60
    while time.time() < deadline and len(_group(proc.pid)) < STARTED[entry]:
        time.sleep(0.2)
    assert len(_group(proc.pid)) >= STARTED[entry], "the workers never started"
    while time.time() < deadline and sum(_with_numpy(pid) for pid in _group(proc.pid)) < WORKING[entry]:
        time.sleep(0.2)


@pytest.mark.skipif(sys.platform != "linux", reason="process groups and /proc")
@ENTRIES
def test_ctrl_c_during_a_parallel_stage_exits_130_and_leaves_no_worker(tmp_path, entry):
    cfg = tmp_path / "rig.toml"
    cfg.write_text(config_text())
    env = dict(os.environ, SHIMMY_CACHE_DIR=str(tmp_path / "cache"))
    args = [
        sys.executable,
        "-m",
        entry,
        "chart",
        "--config",
        str(cfg),
        "--out",
        str(tmp_path / "o"),
        "--jobs",
        "2",
        "--quiet",
        "--method",
        "dense",  # ~20 s: still running when the interrupt comes
    ]
    proc = _as_from_a_terminal(args, env)
    _wait_for_workers(proc, entry)
    time.sleep(1.0)
    os.killpg(proc.pid, signal.SIGINT)
    _ended_interrupted(proc)


def _as_from_a_terminal(args, env):
    """The command in a process group of its own (a terminal's Ctrl-C goes to the group), with
    Ctrl-C not ignored, whatever an earlier test left in this process."""
    return subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        start_new_session=True,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _ended_interrupted(proc) -> float:
    """Exit 130 with one last line "interrupted...", no traceback, and no process of its group
    left 20 s later; the seconds it took to exit."""
    sent = time.time()
    _, err = proc.communicate(timeout=60)
    took = time.time() - sent
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err and "Error" not in err, err
    assert err.strip().splitlines()[-1].startswith("interrupted"), err
    deadline = time.time() + 20
    while time.time() < deadline and _group(proc.pid):
        time.sleep(0.2)
    assert not _group(proc.pid), "processes outlived the command"
    return took


def _parts(folder: Path) -> list[str]:
    return [p.name for p in folder.rglob(".*.part")] if folder.exists() else []


def _imports_underway(proc, out):
    time.sleep(0.1)  # the interpreter runs, numpy and the stages are far from imported


def _workers_starting(proc, out):
    # main, multiprocessing's resource tracker and the fork server, then loky's resource
    # tracker: started inside the call that starts the workers
    deadline = time.time() + 60
    while time.time() < deadline and len(_group(proc.pid)) < 4:
        time.sleep(0.005)


def _figure_written(proc, out):
    deadline = time.time() + 60
    while time.time() < deadline and not any(".chart." in name for name in _parts(out)):
        time.sleep(0.002)


@pytest.mark.skipif(sys.platform != "linux", reason="process groups and /proc")
@pytest.mark.parametrize(
    "instant, method",
    [(_imports_underway, "dense"), (_workers_starting, "dense"), (_figure_written, "dense-free")],
    ids=["imports", "worker-start", "figure"],
)
def test_ctrl_c_at_any_instant_exits_130_without_traceback_or_part_file(tmp_path, instant, method):
    """A terminal's Ctrl-C (SIGINT to the whole process group) of the console script: while
    it imports, while its workers start (held, then honoured: the dense chart would run
    ~15 s more), while a figure is written. Exit 130, one line, no traceback, no temporary
    file, no process left."""
    cfg = tmp_path / "rig.toml"
    cfg.write_text(config_text())
    out = tmp_path / "o"
    args = [sys.executable, "-m", "shimmy_cli.launch", "chart", "--config", str(cfg), "--out", str(out), "--quiet"]
    args += ["--method", "dense"] if method == "dense" else []
    env = dict(os.environ, SHIMMY_CACHE_DIR=str(tmp_path / "cache"))
    proc = _as_from_a_terminal(args, env)
    instant(proc, out)
    assert proc.poll() is None, "the command ended before the instant"
    os.killpg(proc.pid, signal.SIGINT)
    assert _ended_interrupted(proc) < 8, "the Ctrl-C was not honoured: the command ran on"
    assert not _parts(out), _parts(out)


def test_stale_temporary_files_of_a_killed_run_are_removed_by_the_next(tmp_path):
    """A run killed outright (SIGKILL) leaves its temporary files; the next command into the
    folder removes them, and keeps the ones of a writer still alive."""
    out = tmp_path / "o"
    (out / "design-b_t" / "l=0.1").mkdir(parents=True)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = [out / f".chart.png.{dead.pid}.abc.part", out / "design-b_t" / "l=0.1" / f".hopf.parquet.{dead.pid}.x.part"]
    stale.append(out / ".chart.pdf.q1w2e3.part")  # the older naming, without a pid
    alive = out / f".sections.png.{os.getpid()}.def.part"
    for f in [*stale, alive]:
        f.write_text("half")
    cfg = tmp_path / "rig.toml"
    cfg.write_text(config_text())
    command = ["chart", "--config", str(cfg), "--out", str(out), "--n-v", "3", "--n-l", "2", "--jobs", "1", "--quiet"]
    result = CliRunner().invoke(app, command, env={"SHIMMY_CACHE_DIR": str(tmp_path / "cache")})
    assert result.exit_code == 0, result.output
    assert not any(f.exists() for f in stale) and alive.exists()


def _group(pgid):
    """Live (not zombie) processes of a process group."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                out.append(int(entry.name))
    return out


@pytest.mark.skipif(sys.platform != "linux", reason="process groups and /proc")
@ENTRIES
def test_workers_die_with_a_killed_parent(tmp_path, entry):
    cfg = tmp_path / "rig.toml"
    cfg.write_text(config_text())
    env = dict(os.environ, SHIMMY_CACHE_DIR=str(tmp_path / "cache"))
    args = [sys.executable, "-m", entry, "chart", "--config", str(cfg), "--out", str(tmp_path / "o"), "--quiet"]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True)
    _wait_for_workers(proc, entry)
    time.sleep(1.0)
    proc.kill()
    proc.wait(timeout=10)
    deadline = time.time() + 20
    while time.time() < deadline and _group(proc.pid):
        time.sleep(0.2)
    left = _group(proc.pid)
    for pid in left:  # do not leave them behind even when the test fails
        os.kill(pid, signal.SIGKILL)
    assert not left, "worker processes outlived their killed parent"


def test_jobs_beyond_the_cores_are_capped_with_a_note(tmp_path):
    config = _small_config(tmp_path).path
    result = CliRunner().invoke(
        app, ["chart", "--config", str(config), "--out", str(tmp_path / "o"), "--quiet", "--jobs", "1000"]
    )
    assert result.exit_code == 0, result.output
    assert f"--jobs 1000 is more than the {os.cpu_count()} cores here" in result.output


def test_an_unreadable_cache_entry_is_recomputed_with_a_note(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(tmp_path / "cache"))
    value, hit = cache.cached_compute("chart", "k" * 20, lambda: {"x": 1})
    assert value == {"x": 1} and not hit
    func = store.memory(True).cache(cache._keyed_value, ignore=["compute"])
    entry = Path(func.store_backend.location) / func.func_id / func._get_args_id("chart", "k" * 20, None) / "output.pkl"
    entry.write_bytes(entry.read_bytes()[:10])  # truncated
    value, hit = cache.cached_compute("chart", "k" * 20, lambda: {"x": 2})
    assert value == {"x": 2} and not hit
    err = capsys.readouterr().err
    assert "unreadable: recomputed" in err and "Traceback" not in err


def test_a_densely_sampled_unstable_branch_is_one_dashed_line():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from shimmy_cli.plotting import _draw_labelled_section

    n = 60
    stable = [False] * 40 + [True] * 20
    data = pd.DataFrame(
        dict(branch_id=0, V=[0.5 + 0.001 * i for i in range(n)], psi_max=[0.01] * n, kind="regular", stable=stable)
    )
    fig, ax = plt.subplots()
    _draw_labelled_section(ax, data)
    styles = [line.get_linestyle() for line in ax.get_lines() if len(line.get_xdata()) > 1]
    assert styles == ["--", "-"]  # one line per stretch, so the dash pattern shows
    plt.close(fig)


def test_no_old_figure_is_left_beside_new_tables(tmp_path, monkeypatch):
    """A run killed while drawing leaves no figure of the earlier tables; the next run draws it."""
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(tmp_path / "cache"))
    config = _small_config(tmp_path)
    out = tmp_path / "o"
    registry.ensure("chart", config, out, SERIAL)
    assert (out / "chart.png").is_file()

    def killed(*args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(store, "save_figure", killed)
        with pytest.raises(KeyboardInterrupt):
            registry.ensure("chart", config, out, SERIAL, overrides=dict(n_v=7))
    assert (out / "chart.parquet").is_file() and not (out / "chart.png").exists()
    again = registry.ensure("chart", config, out, SERIAL, overrides=dict(n_v=7))
    assert again.status == "current" and (out / "chart.png").is_file()


@pytest.mark.parametrize("option", [["--trivial-tol", "0"], ["--max-intervals", "3"], ["--trivial-tol", "nan"]])
def test_bad_floquet_settings_are_refused_before_any_upstream_work(tmp_path, option):
    out = tmp_path / "o"
    result = CliRunner().invoke(
        app, ["floquet", "--config", str(ROOT / "configs" / "paper-damped.toml"), "--out", str(out), *option]
    )
    refused(result, [f"{option[0]} {option[1]}"])  # named as the user typed it
    assert not out.exists()  # not even the chart was computed


def test_ctrl_c_while_workers_are_spawned_is_held_and_honoured_after():
    """What `Executor.submit` does around starting its workers: a process started inside
    `sigint_held` is born with SIGINT blocked (it never sees one while it imports), a Ctrl-C
    that arrives inside the block is not lost but raised as KeyboardInterrupt when the block
    ends, and the parent's own handler is back afterwards."""
    from shimmy_cli.processes import sigint_held

    probe = [sys.executable, "-c", "import signal; print(signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, set()))"]
    # as from a terminal (a run in the background may have started with SIGINT ignored)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    reached_end_of_block = False
    try:
        with pytest.raises(KeyboardInterrupt):
            with sigint_held():
                inside = subprocess.run(probe, capture_output=True, text=True, check=True).stdout.strip()
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
                reached_end_of_block = True
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        outside = subprocess.run(probe, capture_output=True, text=True, check=True).stdout.strip()
    finally:
        signal.signal(signal.SIGINT, before)
    assert reached_end_of_block  # held: the block ran to its end
    assert (inside, outside) == ("True", "False")
