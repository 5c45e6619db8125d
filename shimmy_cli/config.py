"""Configuration files (TOML): model parameters and study settings, validated and hashed.

A config has a `[model]` table with exactly the keys of `ModelParameters` (SI units) and
optional study tables such as `[chart]`; command-line options override study settings.
Every problem raises `ShimmyInputError` with a one-line message naming the key and value.
"""

from __future__ import annotations

import difflib
import hashlib
import math
import tomllib
from contextvars import ContextVar
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

from .errors import ShimmyInputError, no_file, plain
from .model.parameters import ModelParameters
from .model.stretched_string import StretchedStringParameters
from .provenance import model_record, stable_hash

# The tyre models a config's [model] table can name (`tyre = "..."`, the brush by default):
# each a model class (`model.interface`) declaring its keys' checks (POSITIVE, NON_NEGATIVE,
# RANGES).
TYRES = {"brush": ModelParameters, "stretched_string": StretchedStringParameters}
# The tables a config may hold: [model] and one per stage's settings.
TABLES = (
    "model",
    "plane",
    "chart",
    "hopf",
    "curves",
    "fold_curves",
    "domains",
    "continuation",
    "floquet",
    "labels",
    "compare",
    "fit",
    "treadmill",
    "design",
)


@dataclass(frozen=True)
class Config:
    """A loaded configuration: its name (file stem), model parameters and raw study tables."""

    name: str
    path: Path
    model: ModelParameters
    study: dict

    @property
    def hash(self) -> str:
        """Short SHA-256 of the model parameters (canonical JSON)."""
        return stable_hash(model_record(self.model))


def _number(table: str, key: str, value, source: str = "config") -> float:
    return _finite(f"{source}: [{table}] {key} = {value!r}", value)


def did_you_mean(word: str, choices) -> str:
    """' (did you mean X?)' for the closest of choices to a mistyped word, else ''."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


def parse_model(table: dict, source: str = "config"):
    """Validate a `[model]` table and build its model: the tyre it names (`tyre`, the brush by
    default), its keys checked as that model declares."""
    table = dict(table)
    tyre = table.pop("tyre", "brush")
    if tyre not in TYRES:
        raise ShimmyInputError(
            f"{source}: [model] tyre = {tyre!r} is no tyre model{did_you_mean(str(tyre), TYRES)} (tyres: {', '.join(TYRES)})"
        )
    cls = TYRES[tyre]
    cls = cls.variant(table) if hasattr(cls, "variant") else cls
    keys = tuple(f.name for f in fields(cls))
    missing = [k for k in keys if k not in table]
    unknown = sorted(set(table) - set(keys))
    if missing:
        # a stray key beside a missing one is most likely the missing one mistyped
        stray = next((u for u in unknown if did_you_mean(u, missing)), None)
        hint = f"; [model] {stray} is no key{did_you_mean(stray, missing)}" if stray else ""
        raise ShimmyInputError(f"{source}: missing key [model] {missing[0]}{hint}")
    if unknown:
        raise ShimmyInputError(
            f"{source}: unknown key [model] {unknown[0]}{did_you_mean(unknown[0], keys)} (allowed: tyre, {', '.join(keys)})"
        )
    values = {k: _number("model", k, table[k], source) for k in keys}
    for k in cls.POSITIVE:
        if values[k] <= 0:
            raise ShimmyInputError(f"{source}: [model] {k} = {table[k]!r} must be positive")
    for k in cls.NON_NEGATIVE:
        if values[k] < 0:
            raise ShimmyInputError(f"{source}: [model] {k} = {table[k]!r} must not be negative")
    for k, (lo, hi, why) in cls.RANGES.items():
        if not lo <= values[k] <= hi:
            raise ShimmyInputError(f"{source}: [model] {k} = {table[k]!r} is outside [{lo:g}, {hi:g}] ({why})")
    return cls(**values)


def load_config(path) -> Config:
    """Read and validate a TOML config file."""
    path = Path(path)
    if path.is_dir():
        raise ShimmyInputError(f"config {str(path)!r} is a directory, not a TOML file")
    if not path.is_file():
        raise ShimmyInputError(f"config file {str(path)!r} {no_file(path)}")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ShimmyInputError(f"config {path}: not valid TOML ({exc})") from None
    except OSError as exc:
        raise ShimmyInputError(f"config {path} cannot be read ({exc.strerror})") from None
    for key, value in data.items():
        if not isinstance(value, dict):
            raise ShimmyInputError(
                f"{path}: top-level key {key} = {value!r}: every key belongs in a table ([model], [chart], ...)"
            )
        if key not in TABLES:
            hint = did_you_mean(f"[{key}]", [f"[{t}]" for t in TABLES])
            raise ShimmyInputError(f"{path}: unknown table [{key}]{hint} (allowed: {', '.join(TABLES)})")
    if not isinstance(data.get("model"), dict):
        raise ShimmyInputError(f"{path}: missing table [model]")
    model = parse_model(data["model"], str(path))
    study = {k: v for k, v in data.items() if k != "model"}
    return with_plane(Config(name=path.stem, path=path, model=model, study=study))


def base_model(model):
    """The model itself, or the base model of a parameter plane."""
    from .model.plane import ParameterPlane

    return model.base if isinstance(model, ParameterPlane) else model


def caster_plane(config: Config) -> Config:
    """The config in the (V, l) plane whatever its `[plane]` table says: for the commands whose
    caster lengths are physical (simulate, treadmill, compare-measurements, design)."""
    if base_model(config.model) is config.model:
        return config
    return replace(config, model=base_model(config.model), name=Path(config.path).stem if config.path else config.name)


def with_plane(config: Config, **overrides) -> Config:
    """The config in the plane (V, parameter) its `[plane]` table (then the overrides:
    parameter, caster_length) names: its model a `model.plane.ParameterPlane` and its name
    `<file stem>-<parameter>` (its own results folder); the config itself in the (V, l) plane."""
    from .model.plane import CASTER, in_plane

    base = base_model(config.model)
    s = plane_settings(replace(config, model=base), **overrides)
    stem = config.path.stem
    if s.parameter == CASTER:
        return replace(config, model=base, name=stem)
    return replace(config, model=in_plane(base, s.parameter, s.caster_length), name=f"{stem}-{s.parameter}")


class _Settings:
    """Base of the stages' settings dataclasses. Each field is declared once (see `setting`):
    its help, unit, default and bounds, from which the command-line options, their --help
    and the refusals are made."""

    def as_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


def setting(
    default,
    *,
    help: str,
    unit: str = "",
    minimum=None,
    exclusive=False,
    below=None,
    choices=None,
    why="",
    option: str | None = None,
    default_text: str | None = None,
    alias: str | None = None,
):
    """A settings field, declared once: help (one sentence), unit, its bounds (value > minimum
    (exclusive) or ≥ minimum, value < below, value in choices; `why` is added to a refusal),
    option: the command-line option where it is not --NAME-WITH-DASHES, alias: a second name of
    that option, default_text: what a default of None means."""
    meta = dict(help=help, unit=unit, minimum=minimum, exclusive=exclusive, below=below, choices=choices, why=why)
    return field(default=default, metadata=meta | dict(option=option, default_text=default_text, alias=alias))


def _axis_low(default, what: str, **more):
    """The lower end l_min of a window's second axis: a caster length [m], in a parameter plane
    the parameter's lowest value (its option's alias --p-min)."""
    help_text = f"{what} (a plane's parameter: its lowest value)."
    return setting(default, help=help_text, unit="m", minimum=0, why="caster length", alias="--p-min", **more)


def _axis_high(default, what: str, **more):
    """The upper end l_max of a window's second axis (alias --p-max)."""
    help_text = f"{what} (a plane's parameter: its highest value)."
    return setting(default, help=help_text, unit="m", below=MAX_CASTER, why="m", alias="--p-max", **more)


def option_name(f) -> str:
    """The command-line option of a settings field."""
    return f.metadata.get("option") or "--" + f.name.replace("_", "-")


# How a setting given as an override is named in a message: "cli" (`--v-max 0.2`, set by the
# command line) or "python" (`v_max=0.2`, the Python API's keyword).
OPTION_STYLE: ContextVar[str] = ContextVar("shimmy_option_style", default="python")


class _Namer:
    """Names a setting as the user gave it: the option or keyword they typed, the config
    table's line (and file), or the default."""

    def __init__(self, cls, table: str, config: Config | None, given: set[str], aliased: bool = False):
        self.fields = {f.name: f for f in fields(cls)}
        self.table, self.config, self.given = table, config, given
        self.aliased = aliased  # a parameter plane: a window's option is named by its alias (--p-min)

    def _option(self, key: str) -> str:
        f = self.fields[key]
        return (self.aliased and f.metadata.get("alias")) or option_name(f)

    def __call__(self, key: str, value) -> str:
        if key in self.given:
            if OPTION_STYLE.get() == "cli":
                option = self._option(key)
                values = value if isinstance(value, (list, tuple)) else [value]
                return " ".join(f"{option} {plain(v)}" for v in values)
            return f"{key}={plain(value)}"
        in_file = self.config is not None and key in self.config.study.get(self.table, {})
        return (f"{self.config.path}: " if in_file else "") + f"[{self.table}] {key} = {plain(value)}"

    def label(self, key: str) -> str:
        """The setting's name as the user gave it, without its value."""
        if key in self.given:
            return self._option(key) if OPTION_STYLE.get() == "cli" else key
        return f"[{self.table}] {key}"


def _rule_broken(f, value) -> str | None:
    m = f.metadata
    if not m or value is None:
        return None
    if m.get("choices") is not None and value not in m["choices"]:
        return "must be " + " or ".join(repr(c) for c in m["choices"])
    lo, hi = m.get("minimum"), m.get("below")
    if lo is not None and not (value > lo if m["exclusive"] else value >= lo):
        if lo == 0:
            return "must be positive" if m["exclusive"] else "must not be negative"
        return f"must be greater than {lo:g}" if m["exclusive"] else f"must be at least {lo:g}"
    if hi is not None and not value < hi:
        return f"must be at most {hi - 1:g}" if isinstance(value, int) and float(hi).is_integer() else f"must be below {hi:g}"
    return None


def _check_bounds(s, name: _Namer, skip=()):
    for f in fields(s):
        if f.name in skip:
            continue
        broken = _rule_broken(f, getattr(s, f.name))
        if broken:
            why = f.metadata.get("why")
            if why and broken in ("must be positive", "must not be negative"):
                raise ShimmyInputError(f"{name(f.name, getattr(s, f.name))}: {why} {broken}")
            raise ShimmyInputError(f"{name(f.name, getattr(s, f.name))} {broken}" + (f" ({why})" if why else ""))


def _validate_grid(s, name: _Namer, what: str, lo: str, hi: str, n: str):
    vlo, vhi, count = getattr(s, lo), getattr(s, hi), getattr(s, n)
    if vhi <= vlo:
        raise ShimmyInputError(f"{name(hi, vhi)} must be greater than {name(lo, vlo)}")
    if count < 2:
        raise ShimmyInputError(f"{name(n, count)}: the {what} grid needs at least 2 points")


def _convert(label: str, kind: str, value):
    """value as the field's kind (str, int, float, tuple of floats or of strings); label names it."""
    if kind == "str":
        if not isinstance(value, str):
            raise ShimmyInputError(f"{label} must be a string")
        return value
    if kind.startswith("tuple[str"):
        if value is None:
            return None
        if not isinstance(value, (list, tuple)) or not value or not all(isinstance(v, str) for v in value):
            raise ShimmyInputError(f"{label} must be a non-empty list of strings")
        return tuple(value)
    if kind.startswith("tuple"):
        if value is None:
            return None
        if not isinstance(value, (list, tuple)) or not value:
            raise ShimmyInputError(f"{label} must be a non-empty list of numbers")
        return tuple(_finite(label, v) for v in value)
    number = _finite(label, value)
    if kind == "int":
        if number != int(number):
            raise ShimmyInputError(f"{label} must be an integer")
        number = int(number)
    return number


def _finite(label: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ShimmyInputError(f"{label} is not a finite number")
    return float(value)


def _settings(cls, table_name: str, config: Config | None, overrides: dict):
    """(settings, namer): the settings dataclass from defaults, the config's table, then the
    non-None overrides, every field's declared bounds checked; the namer names a setting as
    the user gave it, for the settings function's own checks."""
    table = dict(config.study.get(table_name, {})) if config else {}
    allowed = {f.name: f.type for f in fields(cls)}
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        where = f"{config.path}: " if config is not None and config.path else ""
        raise ShimmyInputError(
            f"{where}[{table_name}] unknown key {unknown[0]}{did_you_mean(unknown[0], allowed)} (allowed: {', '.join(allowed)})"
        )
    wrong = sorted(set(overrides) - set(allowed))
    if wrong:
        raise ShimmyInputError(
            f"unknown setting {wrong[0]!r} of [{table_name}]{did_you_mean(wrong[0], allowed)} (settings: {', '.join(allowed)})"
        )
    given = {k for k, v in overrides.items() if v is not None}
    # in a parameter plane the second axis' window (l_min, l_max) is the parameter's: given as
    # options (a config table's l_min, l_max are its caster lengths), by default around the
    # base model's value
    in_plane = config is not None and base_model(config.model) is not config.model and "l_min" in allowed
    name = _Namer(cls, table_name, config, given, aliased=in_plane)
    if in_plane:
        table = {k: v for k, v in table.items() if k not in ("l_min", "l_max")}
    table.update({k: overrides[k] for k in given})
    values = {key: _convert(name(key, value), allowed[key].split(" ")[0], value) for key, value in table.items()}
    if in_plane and cls().l_min is not None:
        from .model.plane import default_window

        values = dict(zip(("l_min", "l_max"), default_window(config.model), strict=True)) | values
    s = replace(cls(), **values)
    _check_bounds(s, name, skip=("l_min", "l_max") if in_plane else ())
    if in_plane:
        from .model.plane import check_window

        try:
            check_window(config.model, *(getattr(s, k) for k in ("l_min", "l_max")), name)
        except ValueError as exc:
            raise ShimmyInputError(str(exc)) from None
    return s, name


def _require(condition: bool, message: str):
    if not condition:
        raise ShimmyInputError(message)


def check_caster_lengths(lengths, label: str = "caster length"):
    """Each caster length [m] in [0, MAX_CASTER)."""
    for l in lengths or ():
        _require(math.isfinite(l), f"{label} {plain(l)} is not a finite number")
        _require(l >= 0, f"{label} {plain(l)} must not be negative")
        _require(l < MAX_CASTER, f"{label} {plain(l)} m must be below {MAX_CASTER:g} m")


_SPEED = "towing speed V must be positive"
MAX_SPEED = 100.0  # m/s: beyond 360 km/h the model (a towed caster on a brush tyre) means nothing
MAX_CASTER = 10.0  # m
MAX_GRID_POINTS = 4_000_000
MAX_STEPS_PER_DELAY = 4000  # a map of 4002² numbers: 128 MB, and a dense eigensolve of seconds
MAX_COLUMN_BYTES = 2 * 2**30
MAX_SIMULATION_STEPS = 5_000_000


@dataclass(frozen=True)
class PlaneSettings(_Settings):
    """The plane of the charts and curves: towing speed V against `parameter`, the caster
    length l (the default) or a model parameter (b_t, k, mass, J_C, lC_over_l) at the fixed
    caster length `caster_length` [m]. In such a plane the windows' l_min / l_max are values
    of that parameter, in its unit (docs/planes.md)."""

    parameter: str = setting("l", help="Second axis: l (caster length) or a model parameter, e.g. b_t.")
    caster_length: float | None = setting(
        None,
        help="The fixed caster length of a plane in another parameter than l.",
        unit="m",
        minimum=0,
        below=MAX_CASTER,
        default_text="none: the (V, l) plane",
    )


def plane_settings(config: Config | None = None, **overrides) -> PlaneSettings:
    """Plane settings: defaults < config `[plane]` < overrides; the parameter one of the
    model's, a caster length given exactly when it is not l."""
    from .model.plane import in_plane

    s, name = _settings(PlaneSettings, "plane", config, overrides)
    if config is not None:
        try:
            in_plane(base_model(config.model), s.parameter, s.caster_length)
        except ValueError as exc:
            raise ShimmyInputError(f"{name('parameter', s.parameter)}: {exc}") from None
    return s


@dataclass(frozen=True)
class ChartSettings(_Settings):
    """Grid and resolution of the linear stability chart.

    Towing speeds V in [v_min, v_max] m/s (n_v points), caster lengths l in [l_min, l_max] m
    (n_l points). The semi-discretisation step h is the smaller of delay / min_steps_per_delay
    and one steps_per_period-th of the period of the undelayed oscillation. Boundary points
    are solved at refine_factor times that resolution. method: how the dominant eigenvalue of
    each map is found, fast (Newton on the O(r) characteristic function, verified by the
    argument principle) or dense (all eigenvalues; the reference). A grid point whose
    semi-discretised growth rate lies within exact_margin [1/s] of zero (the scheme's error
    there is about 0.01 1/s) is decided by the count of exact roots in the right half-plane
    (the argument principle on D), its rate polished on D.
    """

    v_min: float = setting(0.1, help="Lowest towing speed.", unit="m/s", minimum=0, exclusive=True, why="towing speed V")
    v_max: float = setting(3.0, help="Highest towing speed.", unit="m/s", below=MAX_SPEED, why="m/s")
    n_v: int = setting(200, help="Number of speeds in the grid.", below=20001)
    l_min: float = _axis_low(0.0, "Shortest caster length")
    l_max: float = _axis_high(0.3, "Longest caster length")
    n_l: int = setting(150, help="Number of caster lengths (a plane's parameter values) in the grid.", below=20001, alias="--n-p")
    steps_per_period: int = setting(24, help="Semi-discretisation steps per natural period.", minimum=2, below=2001)
    min_steps_per_delay: int = setting(20, help="Least semi-discretisation steps per delay 2a/V.", minimum=2, below=2001)
    refine_factor: int = setting(4, help="Boundary points solved at this many times the grid's resolution.", minimum=1, below=101)
    method: str = setting(
        "fast",
        help="Dominant eigenvalue of each map: fast (Newton, verified by the argument principle) or dense (the reference).",
        choices=("fast", "dense"),
    )
    exact_margin: float = setting(
        0.05,
        help="Grid points whose growth rate lies within this of zero are decided by the exact root count.",
        unit="1/s",
        minimum=0,
        below=1e6,
    )


def chart_settings(config: Config | None = None, **overrides) -> ChartSettings:
    """Chart settings: defaults < config `[chart]` < overrides; validated, and the work they
    ask for bounded (with the config's model)."""
    s, name = _settings(ChartSettings, "chart", config, overrides)
    _validate_grid(s, name, "speed", "v_min", "v_max", "n_v")
    _validate_grid(s, name, "caster-length", "l_min", "l_max", "n_l")
    _require(
        s.n_v * s.n_l <= MAX_GRID_POINTS,
        f"{name('n_v', s.n_v)} x {name('n_l', s.n_l)} = {s.n_v * s.n_l} grid points: at most {MAX_GRID_POINTS}",
    )
    if config is not None:
        _check_chart_work(config.model, s, name)
    return s


def _check_chart_work(p: ModelParameters, s: ChartSettings, name: _Namer):
    """Refuse a chart whose semi-discretised maps would not fit: the lowest speed has the
    longest delay and so the most steps r per delay; a map is (r + 2)² numbers, and a grid
    column stacks n_l of them."""
    from .model.linear import semi_discretisation_steps

    l_worst = max(
        s.l_min, s.l_max, key=lambda l: semi_discretisation_steps(p, s.v_min, l, s.steps_per_period, s.min_steps_per_delay)
    )
    r = int(semi_discretisation_steps(p, s.v_min, l_worst, s.steps_per_period, s.min_steps_per_delay))
    column_bytes = s.n_l * (r + 2) ** 2 * 8
    _require(
        r <= MAX_STEPS_PER_DELAY and column_bytes <= MAX_COLUMN_BYTES,
        f"{name('v_min', s.v_min)} m/s needs {r} semi-discretisation steps per delay (maps of {r + 2}² numbers, "
        f"{column_bytes / 2**30:.3g} GiB per speed): at most {MAX_STEPS_PER_DELAY} steps and "
        f"{MAX_COLUMN_BYTES / 2**30:g} GiB; raise v_min or lower steps_per_period / min_steps_per_delay / n_l",
    )


@dataclass(frozen=True)
class SimulationSettings(_Settings):
    """One simulated run: speed V [m/s], caster length l [m], kick ψ(0) [rad], Ω(0) [rad/s],
    duration t_end [s], time step dt [s] (None: tied to the delay and the natural period)."""

    speed: float
    caster_length: float
    psi0: float
    omega0: float = 0.0
    t_end: float = 10.0
    dt: float | None = None


def simulation_settings(speed, caster_length, psi0, omega0=0.0, t_end=10.0, dt=None, model=None) -> SimulationSettings:
    """Validated simulation settings; with the model, the step dt [s] is bounded by the
    scheme's accuracy (a quarter of the delay 2a/V, an eighth of the natural period), the
    kick Ω(0) by one radian's worth at the natural frequency, and t_end / dt by the memory."""
    for key, value in dict(speed=speed, caster_length=caster_length, psi0=psi0, omega0=omega0, t_end=t_end).items():
        _finite(f"{key} = {plain(value)}", value)
    if dt is not None:
        _finite(f"dt = {plain(dt)}", dt)
    _require(speed > 0, f"speed = {speed!r}: {_SPEED}")
    _require(speed < MAX_SPEED, f"speed = {speed!r} m/s must be below {MAX_SPEED:g} m/s")
    _require(caster_length >= 0, f"caster_length = {caster_length!r} must not be negative")
    _require(caster_length < MAX_CASTER, f"caster_length = {caster_length!r} m must be below {MAX_CASTER:g} m")
    _require(t_end > 0, f"t_end = {t_end!r} must be positive")
    _require(abs(psi0) < 1.0, f"psi0 = {psi0!r}: a kick of a radian or more is outside the model (|psi0| < 1 rad)")
    _require(dt is None or dt > 0, f"dt = {dt!r} must be positive")
    if model is not None:
        from .model.linear import reference_frequency
        from .model.simulate import default_time_step

        omega_ref = float(reference_frequency(model, caster_length))
        _require(
            abs(omega0) < omega_ref,
            f"omega0 = {omega0!r} rad/s: a kick of a radian or more is outside the model (|omega0| < {omega_ref:.4g} rad/s here)",
        )
        dt_max = min(2 * model.a / speed / 4, 2 * math.pi / omega_ref / 8)
        _require(
            dt is None or dt <= dt_max,
            f"dt = {dt!r} s is too coarse: at most {dt_max:.3g} s (a quarter of the delay 2a/V, an eighth of the natural period)",
        )
        steps = t_end / (dt or default_time_step(model, speed, caster_length))
        _require(
            steps <= MAX_SIMULATION_STEPS,
            f"t_end = {t_end!r} s needs {steps:.3g} time steps: at most {MAX_SIMULATION_STEPS:g} (shorten t_end or raise dt)",
        )
    return SimulationSettings(float(speed), float(caster_length), float(psi0), float(omega0), float(t_end), dt)


@dataclass(frozen=True)
class TreadmillSettings(_Settings):
    """The measurement protocol on the simulator: the belt speed goes from v_start up in steps
    of v_step [m/s] (at most to v_stop) until shimmy starts, then down until it dies out. Each
    speed is held for dwell [s]; at each step the belt kicks the wheel by a random yaw of at
    most disturbance [rad]; shimmy means a late amplitude above threshold [rad]."""

    v_start: float = setting(0.3, help="First belt speed.", unit="m/s", minimum=0, exclusive=True, why="towing speed V")
    v_stop: float = setting(1.5, help="Highest belt speed.", unit="m/s", below=MAX_SPEED, why="m/s")
    v_step: float = setting(0.02, help="Speed step.", unit="m/s", minimum=0, exclusive=True)
    dwell: float = setting(8.0, help="Time held at each speed.", unit="s", minimum=0, exclusive=True, below=3601, why="s")
    disturbance: float = setting(5e-4, help="Largest random yaw kick per step.", unit="rad", minimum=0, below=1, why="rad")
    threshold: float = setting(5e-3, help="Late amplitude that counts as shimmy.", unit="rad", minimum=0, exclusive=True)
    seed: int = setting(0, help="Seed of the random kicks.")


def treadmill_settings(config: Config | None = None, **overrides) -> TreadmillSettings:
    s, name = _settings(TreadmillSettings, "treadmill", config, overrides)
    _require(s.v_stop > s.v_start, f"{name('v_stop', s.v_stop)} must be greater than {name('v_start', s.v_start)}")
    speeds = (s.v_stop - s.v_start) / s.v_step
    _require(speeds <= 10_000, f"{name('v_step', s.v_step)} gives {speeds:.3g} speeds from v_start to v_stop: at most 10000")
    return s


@dataclass(frozen=True)
class HopfSettings(_Settings):
    """δ by first-harmonic balance: evaluation amplitude [rad] of ψ = r cos ωt, tips in the
    patch per mesh, and |δ| [1/(s rad)] below which a boundary point counts as neutral."""

    amplitude: float = setting(
        1e-4,
        help="Amplitude of the critical mode used to evaluate δ.",
        unit="rad",
        minimum=0,
        exclusive=True,
        below=0.01,
        why="rad: a small cycle",
    )
    tips_per_patch: int = setting(200, help="Bristle tips in the contact patch on the mesh of δ.", minimum=20)
    neutral_tol: float = setting(1.0, help="|δ| below which a point counts as neutral.", unit="1/(s rad)", minimum=0)


def hopf_settings(config: Config | None = None, **overrides) -> HopfSettings:
    return _settings(HopfSettings, "hopf", config, overrides)[0]


_CHARTS = "the chart's"


@dataclass(frozen=True)
class CurveSettings(_Settings):
    """Two-parameter curves in the window V ∈ [v_min, v_max] m/s, l ∈ [l_min, l_max] m (each
    left out: the chart's). Hopf curves are started from every sign change of the residual on
    l_levels levels of l and phi_levels levels of the delay phase, and followed with steps of
    at most step_max (scaled (φ [rad], l / (window height / 30))); points added where a chord
    strays from the curve by more than max_sag, or neighbours are more than max_gap apart, in
    (V [m/s], l / 0.1 m)."""

    v_min: float | None = setting(
        None, help="Lowest towing speed.", unit="m/s", minimum=0, exclusive=True, why="towing speed V", default_text=_CHARTS
    )
    v_max: float | None = setting(
        None, help="Highest towing speed.", unit="m/s", below=MAX_SPEED, why="m/s", default_text=_CHARTS
    )
    l_min: float | None = _axis_low(None, "Shortest caster length", default_text=_CHARTS)
    l_max: float | None = _axis_high(None, "Longest caster length", default_text=_CHARTS)
    l_levels: int = setting(25, help="Levels of l scanned for starts of Hopf curves.", minimum=2, below=1001)
    phi_levels: int = setting(400, help="Levels of the delay phase scanned for starts of Hopf curves.", minimum=2, below=10001)
    step_max: float = setting(0.2, help="Largest step along a Hopf curve (scaled).", minimum=0, exclusive=True, below=2.0)
    # bounded below: each chord is cut into up to gap / max_gap or sqrt(stray / max_sag) pieces
    max_gap: float = setting(
        0.05,
        help="Largest distance of neighbouring curve points in (V [m/s], l / 0.1 m).",
        minimum=1e-3,
        below=1.0,
        why="a smaller one multiplies the points",
    )
    max_sag: float = setting(
        1e-4,
        help="Largest stray of a chord from the curve in (V [m/s], l / 0.1 m).",
        minimum=1e-7,
        below=0.1,
        why="a smaller one multiplies the points",
    )


def curve_settings(config: Config | None = None, **overrides) -> CurveSettings:
    s, name = _settings(CurveSettings, "curves", config, overrides)
    if s.v_min is not None and s.v_max is not None:
        _require(s.v_max > s.v_min, f"{name('v_max', s.v_max)} must be greater than {name('v_min', s.v_min)}")
    if s.l_min is not None and s.l_max is not None:
        _require(s.l_max > s.l_min, f"{name('l_max', s.l_max)} must be greater than {name('l_min', s.l_min)}")
    return s


@dataclass(frozen=True)
class FoldCurveSettings(_Settings):
    """Fold-of-cycles curves, continued from the sections' folds on the continuation's mesh
    and window, end where the fold cycle's ψ_max falls below stop_amplitude [rad] (next to a
    degenerate Hopf point). A fold at a kink is continued in l by the pseudo-arclength engine
    (kink_*: its steps in the scaled plane V / 0.05 m/s, l / 0.01 m, its Newton options), a
    smooth fold by the predictor and the turning point on the normal line (smooth_*)."""

    stop_amplitude: float = setting(
        1e-3,
        help="Fold-cycle amplitude below which a fold curve ends (next to a degenerate Hopf point).",
        unit="rad",
        minimum=0,
        exclusive=True,
        below=0.05,
        why="rad",
    )
    kink_step: float = setting(
        0.3, help="First step of a fold curve at kinks (scaled: V / 0.05 m/s, l / 0.01 m).", minimum=0, exclusive=True
    )
    kink_step_max: float = setting(1.0, help="Largest step of a fold curve at kinks (scaled).", minimum=0, exclusive=True)
    kink_step_min: float = setting(1e-3, help="Smallest step of a fold curve at kinks (scaled).", minimum=0, exclusive=True)
    kink_max_points: int = setting(200, help="Most points of a stretch of a fold curve at kinks.", minimum=2, below=100_001)
    kink_newton_tol: float = setting(
        1e-9, help="Newton tolerance on the kink condition's system.", minimum=0, exclusive=True, below=1
    )
    kink_newton_max_iter: int = setting(8, help="Most Newton iterations a point of a fold curve at kinks.", minimum=1, below=101)
    smooth_step: float = setting(0.4, help="First step of a smooth fold curve (scaled).", minimum=0, exclusive=True)
    smooth_step_max: float = setting(1.6, help="Largest step of a smooth fold curve (scaled).", minimum=0, exclusive=True)
    smooth_max_points: int = setting(60, help="Most points of a smooth stretch of a fold curve.", minimum=2, below=100_001)


def fold_curve_settings(config: Config | None = None, **overrides) -> FoldCurveSettings:
    return _settings(FoldCurveSettings, "fold_curves", config, overrides)[0]


@dataclass(frozen=True)
class DomainSettings(_Settings):
    """The nonlinear chart from the curves, in the continuation's window: nonlinear_chart.parquet
    samples the polygons on n_v speeds × n_l caster lengths."""

    n_v: int = setting(521, help="Speeds of the sampled nonlinear chart.", minimum=2, below=10_001)
    n_l: int = setting(201, help="Caster lengths of the sampled nonlinear chart.", minimum=2, below=10_001)


def domain_settings(config: Config | None = None, **overrides) -> DomainSettings:
    return _settings(DomainSettings, "domains", config, overrides)[0]


@dataclass(frozen=True)
class ContinuationSettings(_Settings):
    """Limit-cycle continuation in V along sections of fixed caster length.

    Sections: n_sections caster lengths evenly in [l_min, l_max] [m], or the explicit list
    caster_lengths [m]. Speed window [v_min, v_max] m/s. Collocation: `intervals` Lagrange
    pieces of `degree`. Each branch starts at a Hopf point on its cone with amplitude
    start_amplitude [rad]; step, step_max, step_min: arclength steps in the scaled metric
    (a branch ends where Newton fails down to step_min); newton_tol, newton_max_iter: a
    point's Newton; jacobian: analytic or dense-fd.
    """

    n_sections: int = setting(5, help="Number of sections in [l-min, l-max] (without --section).", minimum=1, below=1001)
    l_min: float = _axis_low(0.1, "Shortest section caster length")
    l_max: float = _axis_high(0.3, "Longest section caster length")
    v_min: float = setting(0.3, help="Lowest speed of the window.", unit="m/s", minimum=0, exclusive=True, why="towing speed V")
    v_max: float = setting(1.6, help="Highest speed of the window.", unit="m/s", below=MAX_SPEED, why="m/s")
    intervals: int = setting(40, help="Collocation intervals per period.", minimum=4, below=1001)
    degree: int = setting(3, help="Degree of the collocation's Lagrange pieces.", minimum=1, below=9)
    start_amplitude: float = setting(
        2e-3,
        help="Amplitude of a branch's first cycle on the Hopf cone.",
        unit="rad",
        minimum=0,
        exclusive=True,
        below=0.05,
        why="rad",
    )
    step: float = setting(0.5, help="First arclength step (scaled).", minimum=0, exclusive=True)
    step_max: float = setting(3.0, help="Largest arclength step (scaled).", minimum=0, exclusive=True)
    step_min: float = setting(1e-3, help="Smallest arclength step (scaled) before a branch ends.", minimum=0, exclusive=True)
    newton_tol: float = setting(1e-9, help="Newton tolerance of a branch point.", minimum=0, exclusive=True, below=1)
    newton_max_iter: int = setting(8, help="Most Newton iterations a branch point.", minimum=1, below=101)
    max_points: int = setting(200, help="Most points of a branch.", minimum=2, below=100_001)
    jacobian: str = setting(
        "analytic", help="The contact's Jacobian: analytic, or dense-fd (the reference).", choices=("analytic", "dense-fd")
    )
    caster_lengths: tuple[float, ...] | None = setting(
        None,
        help="A section: its caster length [m], or in a parameter plane its value of the parameter; repeat for "
        "several (instead of n-sections in [l-min, l-max]; in the (V, l) plane --caster-length too)",
        option="--section",
        default_text="n-sections evenly in [l-min, l-max]",
    )


def continuation_settings(config: Config | None = None, **overrides) -> ContinuationSettings:
    s, name = _settings(ContinuationSettings, "continuation", config, overrides)
    _require(s.v_max > s.v_min, f"{name('v_max', s.v_max)} must be greater than {name('v_min', s.v_min)}")
    _require(s.l_max >= s.l_min, f"{name('l_max', s.l_max)} must not be below {name('l_min', s.l_min)}")
    _require(s.step <= s.step_max, f"{name('step', s.step)} must not exceed {name('step_max', s.step_max)}")
    _require(s.step_min <= s.step, f"{name('step_min', s.step_min)} must not exceed {name('step', s.step)}")
    if config is not None and base_model(config.model) is not config.model:  # sections: values of the parameter
        from .model.plane import check_window

        for value in s.caster_lengths or ():
            _require(math.isfinite(value), f"{name.label('caster_lengths')} {plain(value)} is not a finite number")
            try:
                check_window(config.model, value, None, lambda key, v: f"{name.label('caster_lengths')} {plain(v)}")
            except ValueError as exc:
                raise ShimmyInputError(str(exc)) from None
    else:
        check_caster_lengths(s.caster_lengths, name.label("caster_lengths"))
    _require(len(s.caster_lengths or ()) <= 1000, f"{name.label('caster_lengths')}: at most 1000 sections")
    return s


@dataclass(frozen=True)
class FloquetSettings(_Settings):
    """Multipliers on the continuation's mesh, the contact's part of the variational equation
    averaged over `phases` sub-step shifts of the orbit (the tips enter at mesh instants; the
    average removes the first-order sawtooth that sliding's kinks leave); where the trivial
    multiplier is further than trivial_tol from 1, over 4 times as many shifts up to
    max_phases; where it still is (refine = "all"), or where that error could also change the
    verdict (refine = "stake": |μ_max - 1| < 5 × the error), the orbit is solved again on
    meshes of twice as many intervals, up to max_intervals. check_intervals > 0: every orbit is also solved on that
    mesh, for the two-mesh estimate of μ_max's error."""

    trivial_tol: float = setting(
        1e-3, help="Refine the mesh where the trivial multiplier is further than this from 1.", minimum=0, exclusive=True, below=1
    )
    max_intervals: int = setting(80, help="Finest mesh of the refinement [intervals].", minimum=4, below=1001)
    refine: str = setting(
        "all",
        help="Refine every point whose trivial multiplier is still off (all) or only where that could flip the verdict (stake).",
        choices=("all", "stake"),
    )
    phases: int = setting(
        8,
        help="Average the variational equation's contact derivative over this many sub-step shifts of the orbit (1: none).",
        minimum=1,
        below=257,
    )
    check_intervals: int = setting(
        0,
        help="Solve every orbit again on this many intervals; mu_max_error is then its mu_max's change (0: where refined only).",
        minimum=0,
        below=1001,
    )
    max_phases: int = setting(
        32,
        help="Where the trivial multiplier is off by more than trivial_tol, average over up to this many shifts before refining.",
        minimum=1,
        below=257,
    )


def floquet_settings(config: Config | None = None, **overrides) -> FloquetSettings:
    s, name = _settings(FloquetSettings, "floquet", config, overrides)
    _require(
        s.check_intervals == 0 or s.check_intervals >= 4,
        f"{name('check_intervals', s.check_intervals)} must be 0 (no check) or at least 4 intervals",
    )
    return s


@dataclass(frozen=True)
class LabelSettings(_Settings):
    """Stability labels and the nonlinear chart.

    Simulation judge: at most `periods` periods from the orbit with Ω(0) raised by `kick`
    (relative), time step T / (N substeps), stopped once the factor fitted from 8 or more
    periods is more than 10 margins from 1; a growth factor per period below 1 - margin is
    stable, above 1 + margin unstable, in between undecided. sample: simulated points per stretch of equal
    topology label (besides every Floquet/topology disagreement). n_v: speeds per section of
    the nonlinear chart. confirm_periods: where two distinct stable cycles coexist with an
    unstable rectilinear motion, the simulator runs this many periods from each and the domain
    `two_stable_cycles` stays only where they end on different attractors.
    """

    sample: int = setting(1, help="Simulated points per stretch of equal topology label.", minimum=0, below=101)
    periods: int = setting(25, help="Most periods the simulator judges a cycle over.", minimum=8, below=10_001)
    substeps: int = setting(2, help="Simulator steps per collocation mesh step.", minimum=1, below=101)
    kick: float = setting(2e-3, help="Relative kick of Ω(0) the simulator starts from.", minimum=0, exclusive=True, below=0.1)
    margin: float = setting(
        5e-3,
        help="Margin of the growth factor about 1 within which the simulation is undecided.",
        minimum=0,
        exclusive=True,
        below=0.5,
    )
    n_v: int = setting(1301, help="Speeds per section of the sections' nonlinear chart.", minimum=2, below=1_000_001)
    confirm_periods: int = setting(
        60, help="Periods the simulator runs from each of two stable cycles to confirm them.", minimum=10, below=100_001
    )


def label_settings(config: Config | None = None, **overrides) -> LabelSettings:
    return _settings(LabelSettings, "labels", config, overrides)[0]


@dataclass(frozen=True)
class CompareSettings(_Settings):
    """The measurement file (CSV or Parquet; its content is part of the provenance) and the
    unit of its speeds: ms (m/s) or kmh (km/h)."""

    measurements: str = setting("", help="Measurement file (.csv or .parquet): l, V_onset, V_decay.", default_text="none")
    speed_unit: str = setting("ms", help="Unit of the file's speeds: ms (m/s) or kmh (km/h).")


@dataclass(frozen=True)
class FitSettings(_Settings):
    """`shimmy fit`: the measurement file (as compare's) and the unit of its speeds, an
    optional file of measured shimmy amplitudes at given speeds (l, V, psi_max, psi_max_std), the free
    parameters (any [model] key), bounds NAME=LOW:HIGH in their units (default: the model's
    physical ranges), the number of starting points and the seed of their draws."""

    measurements: str = setting("", help="Measurement file (.csv or .parquet): l, V_onset, V_decay.", default_text="none")
    speed_unit: str = setting("ms", help="Unit of the file's speeds: ms (m/s) or kmh (km/h).")
    amplitudes: str = setting(
        "", help="Optional amplitude file (.csv or .parquet): l, V, psi_max, psi_max_std [rad].", default_text="none"
    )
    free: tuple[str, ...] | None = setting(
        None, help="A parameter to fit (any [model] key, e.g. a or b_t); repeat for several.", default_text="none"
    )
    bound: tuple[str, ...] | None = setting(
        None,
        help="Bounds of a free parameter as NAME=LOW:HIGH in its unit; repeat for several.",
        default_text="the model's physical range",
    )
    starts: int = setting(
        3,
        help="Starting points of the least squares (the config's values, then draws within 10 %, 40 model evaluations each).",
        minimum=1,
        below=101,
    )
    seed: int = setting(0, help="Seed of the starting points' draws.", minimum=0, below=2**31)
    profile: str = setting(
        "check",
        help="check: say where a linearised interval is unreliable; auto: take it from the profile likelihood there "
        "(minutes); off.",
    )

    def free_bounds(self, base) -> dict:
        """{name: (low, high)} of every free parameter, checked against the model's keys."""
        keys = list(base.as_dict())
        free = list(self.free or ())
        if not free:
            raise ShimmyInputError("--free NAME: name at least one parameter to fit (e.g. --free a --free b_t)")
        for n in free:
            if n not in keys:
                raise ShimmyInputError(
                    f"--free {n}: no such model parameter{did_you_mean(n, keys)} (parameters: {', '.join(keys)})"
                )
        if len(set(free)) < len(free):
            raise ShimmyInputError(f"--free {next(n for n in free if free.count(n) > 1)} is given twice")
        ranges = base.RANGES
        out = {n: (float(ranges[n][0]), float(ranges[n][1])) for n in free}
        for text in self.bound or ():
            name, _, span = text.partition("=")
            low, _, high = span.partition(":")
            try:
                lo, hi = float(low), float(high)
            except ValueError:
                raise ShimmyInputError(f"--bound {text}: must be NAME=LOW:HIGH with numbers, e.g. a=0.02:0.08") from None
            if name not in out:
                raise ShimmyInputError(f"--bound {text}: {name!r} is not a free parameter (free: {', '.join(free)})")
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ShimmyInputError(f"--bound {text}: LOW must be below HIGH, both finite")
            out[name] = (lo, hi)
        for n in free:
            v = float(getattr(base, n))
            lo, hi = out[n]
            if not lo <= v <= hi:
                raise ShimmyInputError(f"--free {n}: its start {v:g} (the config's) lies outside its bounds [{lo:g}, {hi:g}]")
        return out


def fit_settings(config: Config | None = None, **overrides) -> FitSettings:
    s, name = _settings(FitSettings, "fit", config, overrides)
    _require(s.profile in ("check", "auto", "off"), f"{name('profile', s.profile)} must be check, auto or off")
    return s


def compare_settings(config: Config | None = None, **overrides) -> CompareSettings:
    s, name = _settings(CompareSettings, "compare", config, overrides)
    _require(bool(s.measurements), "a measurement file is needed (--measurements FILE, or [compare] measurements in the config)")
    _require(not Path(s.measurements).is_dir(), f"measurement file {s.measurements!r} is a folder")
    _require(Path(s.measurements).is_file(), f"measurement file {s.measurements!r} {no_file(s.measurements)}")
    return s


# Each study table of a config: its settings dataclass and settings function.
@dataclass(frozen=True)
class DesignSettings(_Settings):
    """The design question: the intervals of `parameter` in [p_min, p_max] (its unit) for which
    the caster is safe at every towing speed in [v_min, v_max] m/s, at n_l caster lengths evenly
    in [l_min, l_max] m; each caster length's plane (V, parameter) labelled by n_sections
    sections (docs/design.md)."""

    parameter: str = setting("b_t", help="The parameter designed for: any model parameter but a, Fz and mu.")
    v_min: float = setting(
        0.3, help="Lowest speed the caster must be safe at.", unit="m/s", minimum=0, exclusive=True, why="towing speed V"
    )
    v_max: float = setting(1.6, help="Top speed the caster must be safe up to.", unit="m/s", below=MAX_SPEED, why="m/s")
    l_min: float = setting(0.1, help="Shortest caster length.", unit="m", minimum=0, exclusive=True, why="caster length")
    l_max: float = setting(0.3, help="Longest caster length.", unit="m", below=MAX_CASTER, why="m")
    n_l: int = setting(5, help="Number of caster lengths in [l-min, l-max].", minimum=1, below=201)
    p_min: float | None = setting(
        None,
        help="Lowest value of the parameter searched (its unit).",
        default_text="a quarter of the config's value (0.01 where it is 0)",
    )
    p_max: float | None = setting(
        None,
        help="Highest value of the parameter searched (its unit).",
        default_text="twice the config's value (1 where it is 0)",
    )
    n_sections: int = setting(5, help="Sections per plane that label its domains (the stable cycles).", minimum=1, below=101)

    @property
    def caster_lengths(self) -> tuple[float, ...]:
        if self.n_l == 1:
            return (self.l_min,)
        return tuple(self.l_min + k * (self.l_max - self.l_min) / (self.n_l - 1) for k in range(self.n_l))


def design_settings(config: Config | None = None, **overrides) -> DesignSettings:
    """Design settings: defaults < config `[design]` < overrides; the parameter a plane's, its
    window physical, the speed and caster-length windows ordered."""
    from .model.plane import check_window, default_window, in_plane

    s, name = _settings(DesignSettings, "design", config, overrides)
    _require(s.v_max > s.v_min, f"{name('v_max', s.v_max)} must be greater than {name('v_min', s.v_min)}")
    _require(s.l_max >= s.l_min, f"{name('l_max', s.l_max)} must not be below {name('l_min', s.l_min)}")
    if config is None:
        return s
    if s.parameter == "l":
        raise ShimmyInputError(
            f"{name('parameter', s.parameter)}: the caster length is the design's other axis (--l-min/--l-max)"
        )
    try:
        plane = in_plane(base_model(config.model), s.parameter, s.l_min)
    except ValueError as exc:
        raise ShimmyInputError(f"{name('parameter', s.parameter)}: {exc}") from None
    low, high = default_window(plane)
    s = replace(s, p_min=low if s.p_min is None else s.p_min, p_max=high if s.p_max is None else s.p_max)
    for key in ("p_min", "p_max"):
        _finite(name(key, getattr(s, key)), getattr(s, key))
    try:
        check_window(plane, s.p_min, s.p_max, lambda key, v: name("p" + key[1:], v))
    except ValueError as exc:
        raise ShimmyInputError(str(exc)) from None
    _require(s.p_max > s.p_min, f"{name('p_max', s.p_max)} must be greater than {name('p_min', s.p_min)}")
    return s


SETTINGS = {
    "plane": (PlaneSettings, plane_settings),
    "chart": (ChartSettings, chart_settings),
    "hopf": (HopfSettings, hopf_settings),
    "curves": (CurveSettings, curve_settings),
    "fold_curves": (FoldCurveSettings, fold_curve_settings),
    "domains": (DomainSettings, domain_settings),
    "continuation": (ContinuationSettings, continuation_settings),
    "floquet": (FloquetSettings, floquet_settings),
    "labels": (LabelSettings, label_settings),
    "compare": (CompareSettings, compare_settings),
    "fit": (FitSettings, fit_settings),
    "treadmill": (TreadmillSettings, treadmill_settings),
    "design": (DesignSettings, design_settings),
}


def file_hash(path) -> str:
    """SHA-256 of a file's bytes (short)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:20]
