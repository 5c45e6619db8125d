"""Study pipelines: a TOML file listing shimmy commands, run in order (`shimmy run FILE`).

    name = "default"
    description = "..."

    [[step]]
    command = "chart"                       # any shimmy command
    configs = ["paper-undamped", "paper-damped"]   # run once per config (configs/<name>.toml)
    options = { n-sections = 5 }            # its command-line options, without the dashes

A list value repeats the option (caster-length = [0.15, 0.25]); true adds a flag. Every stage
is cached, so running a pipeline again recomputes nothing that has not changed.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from .errors import ShimmyInputError, no_file


@dataclass
class Step:
    command: str
    args: list[str]


def _option_args(options: dict, where: str) -> list[str]:
    args = []
    for key, value in options.items():
        flag = f"--{key}"
        if isinstance(value, bool):
            if value:
                args.append(flag)
        elif isinstance(value, list):
            for v in value:
                args += [flag, str(v)]
        elif isinstance(value, (int, float, str)):
            args += [flag, str(value)]
        else:
            raise ShimmyInputError(f"{where}: option {key} = {value!r} must be a number, string, boolean or list")
    return args


def _config_path(name, where: str, config_dir) -> Path:
    """configs/<name>.toml for a bare name, else an explicit relative path; never absolute or with '..'."""
    if not isinstance(name, str) or not name:
        raise ShimmyInputError(f"{where}: config {name!r} must be a name from {config_dir}/ or a relative path")
    path = Path(name)
    if path.is_absolute() or ".." in path.parts:
        raise ShimmyInputError(f"{where}: config {name!r} must be a name from {config_dir}/ or a relative path without '..'")
    config = path if (len(path.parts) > 1 or path.suffix == ".toml") else Path(config_dir) / f"{name}.toml"
    if not config.is_file():
        raise ShimmyInputError(f"{where}: config {name!r} not found ({config})")
    return config


def load_pipeline(path, commands, config_dir="configs") -> tuple[str, list[Step]]:
    """(name, steps) of a pipeline file; `commands` are the known command names."""
    path = Path(path)
    if not path.is_file():
        raise ShimmyInputError(f"pipeline {str(path)!r} {no_file(path)}")
    try:
        spec = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ShimmyInputError(f"pipeline {str(path)!r} is not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ShimmyInputError(f"pipeline {str(path)!r} is not a text (TOML) file") from None
    raw = spec.get("step", [])
    if not isinstance(raw, list) or not raw:
        raise ShimmyInputError(f"pipeline {str(path)!r} has no [[step]] tables")
    if not all(isinstance(st, dict) for st in raw):
        raise ShimmyInputError(f"pipeline {str(path)!r}: step must be [[step]] tables, not {raw!r}")
    steps = []
    for i, st in enumerate(raw, start=1):
        where = f"{path.name} step {i}"
        command = st.get("command")
        if command not in commands or command == "run":
            raise ShimmyInputError(f"{where}: command {command!r} is not a shimmy command ({', '.join(sorted(commands))})")
        unknown = set(st) - {"command", "configs", "options"}
        if unknown:
            raise ShimmyInputError(f"{where}: unknown key {sorted(unknown)[0]} (allowed: command, configs, options)")
        options = st.get("options", {})
        if not isinstance(options, dict):
            raise ShimmyInputError(f"{where}: options = {options!r} must be a table of command-line options")
        args = _option_args(options, where)
        configs = st.get("configs", [None])
        if not isinstance(configs, list):
            raise ShimmyInputError(f"{where}: configs = {configs!r} must be a list of config names")
        for name in configs:
            config_args = [] if name is None else ["--config", str(_config_path(name, where, config_dir))]
            steps.append(Step(command, [command, *config_args, *args]))
    return spec.get("name", path.stem), steps
