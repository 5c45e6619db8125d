"""Configuration files (TOML): model parameters and study settings, validated and hashed.

A config has a `[model]` table with exactly the keys of `ModelParameters` (SI units) and
optional study tables such as `[chart]`; command-line options override study settings.
Every problem raises `ShimmyInputError` with a one-line message naming the key and value.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from .errors import ShimmyInputError
from .model.parameters import ModelParameters

MODEL_KEYS = tuple(f.name for f in fields(ModelParameters))
_POSITIVE = ("mass", "J_C", "k", "Fz", "mu", "a")
_NON_NEGATIVE = ("lC_over_l", "b_t")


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
        return stable_hash(self.model.as_dict())


def stable_hash(obj) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _number(table: str, key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ShimmyInputError(f"[{table}] {key} = {value!r} is not a finite number")
    return float(value)


def parse_model(table: dict, source: str = "config") -> ModelParameters:
    """Validate a `[model]` table and build the parameters."""
    missing = [k for k in MODEL_KEYS if k not in table]
    if missing:
        raise ShimmyInputError(f"{source}: missing key [model] {missing[0]}")
    unknown = sorted(set(table) - set(MODEL_KEYS))
    if unknown:
        raise ShimmyInputError(f"{source}: unknown key [model] {unknown[0]} (allowed: {', '.join(MODEL_KEYS)})")
    values = {k: _number("model", k, table[k]) for k in MODEL_KEYS}
    for k in _POSITIVE:
        if values[k] <= 0:
            raise ShimmyInputError(f"{source}: [model] {k} = {table[k]!r} must be positive")
    for k in _NON_NEGATIVE:
        if values[k] < 0:
            raise ShimmyInputError(f"{source}: [model] {k} = {table[k]!r} must not be negative")
    return ModelParameters(**values)


def load_config(path) -> Config:
    """Read and validate a TOML config file."""
    path = Path(path)
    if not path.is_file():
        raise ShimmyInputError(f"config file {str(path)!r} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ShimmyInputError(f"config {path}: not valid TOML ({exc})") from None
    if not isinstance(data.get("model"), dict):
        raise ShimmyInputError(f"{path}: missing table [model]")
    model = parse_model(data["model"], str(path))
    study = {k: v for k, v in data.items() if k != "model"}
    return Config(name=path.stem, path=path, model=model, study=study)


class _Settings:
    """Base of the stages' settings dataclasses."""

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class ChartSettings(_Settings):
    """Grid and resolution of the linear stability chart.

    Towing speeds V in [v_min, v_max] m/s (n_v points), caster lengths l in [l_min, l_max] m
    (n_l points). The semi-discretisation step h is the smaller of delay / min_steps_per_delay
    and one steps_per_period-th of the period of the undelayed oscillation. Boundary points
    are solved at refine_factor times that resolution.
    """

    v_min: float = 0.1
    v_max: float = 3.0
    n_v: int = 200
    l_min: float = 0.0
    l_max: float = 0.3
    n_l: int = 150
    steps_per_period: int = 24
    min_steps_per_delay: int = 20
    refine_factor: int = 4


def _validate_grid(table: str, s, name: str, lo: str, hi: str, n: str):
    vlo, vhi, count = getattr(s, lo), getattr(s, hi), getattr(s, n)
    if vhi <= vlo:
        raise ShimmyInputError(f"[{table}] {hi} = {vhi!r} must be greater than {lo} = {vlo!r}")
    if count < 2:
        raise ShimmyInputError(f"[{table}] {n} = {count!r}: the {name} grid needs at least 2 points")


def _settings(cls, table_name: str, config: Config | None, overrides: dict):
    """Build a settings dataclass from defaults, the config's table, then non-None overrides."""
    table = dict(config.study.get(table_name, {})) if config else {}
    allowed = {f.name: f.type for f in fields(cls)}
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ShimmyInputError(f"[{table_name}] unknown key {unknown[0]} (allowed: {', '.join(allowed)})")
    table.update({k: v for k, v in overrides.items() if v is not None})
    values = {}
    for key, value in table.items():
        if allowed[key] == "str":
            if not isinstance(value, str):
                raise ShimmyInputError(f"[{table_name}] {key} = {value!r} must be a string")
            values[key] = value
            continue
        number = _number(table_name, key, value)
        if allowed[key] == "int":
            if number != int(number):
                raise ShimmyInputError(f"[{table_name}] {key} = {value!r} must be an integer")
            number = int(number)
        values[key] = number
    return replace(cls(), **values)


def chart_settings(config: Config | None = None, **overrides) -> ChartSettings:
    """Chart settings: defaults < config `[chart]` < overrides; validated."""
    s = _settings(ChartSettings, "chart", config, overrides)
    if s.v_min <= 0:
        raise ShimmyInputError(f"[chart] v_min = {s.v_min!r}: towing speed V must be positive")
    _validate_grid("chart", s, "speed", "v_min", "v_max", "n_v")
    _validate_grid("chart", s, "caster-length", "l_min", "l_max", "n_l")
    if s.l_min < 0:
        raise ShimmyInputError(f"[chart] l_min = {s.l_min!r}: caster length must not be negative")
    for key in ("steps_per_period", "min_steps_per_delay", "refine_factor"):
        if getattr(s, key) < (1 if key == "refine_factor" else 2):
            raise ShimmyInputError(f"[chart] {key} = {getattr(s, key)!r} must be at least 2")
    return s


def _require(condition: bool, message: str):
    if not condition:
        raise ShimmyInputError(message)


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


def simulation_settings(speed, caster_length, psi0, omega0=0.0, t_end=10.0, dt=None) -> SimulationSettings:
    for key, value in dict(speed=speed, caster_length=caster_length, psi0=psi0, omega0=omega0, t_end=t_end).items():
        _number("simulate", key, value)
    _require(speed > 0, f"speed = {speed!r}: towing speed V must be positive")
    _require(caster_length >= 0, f"caster_length = {caster_length!r} must not be negative")
    _require(t_end > 0, f"t_end = {t_end!r} must be positive")
    _require(abs(psi0) < 1.0, f"psi0 = {psi0!r}: a kick of a radian or more is outside the model (|psi0| < 1 rad)")
    _require(dt is None or dt > 0, f"dt = {dt!r} must be positive")
    return SimulationSettings(float(speed), float(caster_length), float(psi0), float(omega0), float(t_end), dt)


@dataclass(frozen=True)
class TreadmillSettings(_Settings):
    """The measurement protocol on the simulator: the belt speed goes from v_start up in steps
    of v_step [m/s] (at most to v_stop) until shimmy starts, then down until it dies out. Each
    speed is held for dwell [s]; at each step the belt kicks the wheel by a random yaw of at
    most disturbance [rad]; shimmy means a late amplitude above threshold [rad]."""

    v_start: float = 0.3
    v_stop: float = 1.5
    v_step: float = 0.02
    dwell: float = 8.0
    disturbance: float = 5e-4
    threshold: float = 5e-3
    seed: int = 0


def treadmill_settings(config: Config | None = None, **overrides) -> TreadmillSettings:
    s = _settings(TreadmillSettings, "treadmill", config, overrides)
    _require(s.v_start > 0, f"[treadmill] v_start = {s.v_start!r}: towing speed V must be positive")
    _require(s.v_stop > s.v_start, f"[treadmill] v_stop = {s.v_stop!r} must be greater than v_start = {s.v_start!r}")
    _require(s.v_step > 0, f"[treadmill] v_step = {s.v_step!r} must be positive")
    _require(s.dwell > 0, f"[treadmill] dwell = {s.dwell!r} must be positive")
    _require(0 <= s.disturbance < 1, f"[treadmill] disturbance = {s.disturbance!r} must be in [0, 1) rad")
    _require(s.threshold > 0, f"[treadmill] threshold = {s.threshold!r} must be positive")
    return s


@dataclass(frozen=True)
class HopfSettings(_Settings):
    """δ by first-harmonic balance: evaluation amplitude [rad] of ψ = r cos ωt, tips in the
    patch per mesh, and |δ| [1/(s rad)] below which a boundary point counts as neutral."""

    amplitude: float = 1e-4
    tips_per_patch: int = 200
    neutral_tol: float = 1.0


def hopf_settings(config: Config | None = None, **overrides) -> HopfSettings:
    s = _settings(HopfSettings, "hopf", config, overrides)
    _require(0 < s.amplitude < 0.01, f"[hopf] amplitude = {s.amplitude!r} must be in (0, 0.01) rad (a small cycle)")
    _require(s.tips_per_patch >= 20, f"[hopf] tips_per_patch = {s.tips_per_patch!r} must be at least 20")
    _require(s.neutral_tol >= 0, f"[hopf] neutral_tol = {s.neutral_tol!r} must not be negative")
    return s


@dataclass(frozen=True)
class ContinuationSettings(_Settings):
    """Limit-cycle continuation in V along sections of fixed caster length.

    Sections: n_sections caster lengths evenly in [l_min, l_max] [m] (or an explicit list).
    Speed window [v_min, v_max] m/s. Collocation: `intervals` Lagrange pieces of `degree`.
    Each branch starts at a Hopf point on its cone with amplitude start_amplitude [rad];
    step, step_max: arclength steps in the scaled metric; jacobian: analytic or dense-fd.
    """

    n_sections: int = 5
    l_min: float = 0.1
    l_max: float = 0.3
    v_min: float = 0.3
    v_max: float = 1.6
    intervals: int = 40
    degree: int = 3
    start_amplitude: float = 2e-3
    step: float = 0.5
    step_max: float = 3.0
    max_points: int = 200
    jacobian: str = "analytic"


def continuation_settings(config: Config | None = None, **overrides) -> ContinuationSettings:
    s = _settings(ContinuationSettings, "continuation", config, overrides)
    _require(s.jacobian in ("analytic", "dense-fd"), f"jacobian = {s.jacobian!r} must be 'analytic' or 'dense-fd'")
    _require(s.v_min > 0, f"[continuation] v_min = {s.v_min!r}: towing speed V must be positive")
    _require(s.v_max > s.v_min, f"[continuation] v_max = {s.v_max!r} must be greater than v_min = {s.v_min!r}")
    _require(s.l_min >= 0, f"[continuation] l_min = {s.l_min!r}: caster length must not be negative")
    _require(s.l_max >= s.l_min, f"[continuation] l_max = {s.l_max!r} must not be below l_min = {s.l_min!r}")
    _require(s.n_sections >= 1, f"[continuation] n_sections = {s.n_sections!r} must be at least 1")
    _require(
        s.intervals >= 4 and 1 <= s.degree <= 8,
        f"[continuation] intervals = {s.intervals!r}, degree = {s.degree!r}: need at least 4 intervals of degree 1 to 8",
    )
    _require(0 < s.start_amplitude < 0.05, f"[continuation] start_amplitude = {s.start_amplitude!r} must be in (0, 0.05) rad")
    _require(s.max_points >= 2, f"[continuation] max_points = {s.max_points!r} must be at least 2")
    return s


@dataclass(frozen=True)
class LabelSettings(_Settings):
    """Stability labels and the nonlinear chart.

    Simulation judge: `periods` periods from the orbit with Ω(0) raised by `kick` (relative),
    time step T / (N substeps); a growth factor per period below 1 - margin is stable, above
    1 + margin unstable, in between undecided. sample: simulated points per stretch of equal
    topology label (besides every Floquet/topology disagreement). n_v: speeds per section of
    the nonlinear chart.
    """

    sample: int = 1
    periods: int = 25
    substeps: int = 2
    kick: float = 2e-3
    margin: float = 5e-3
    n_v: int = 1301


def label_settings(config: Config | None = None, **overrides) -> LabelSettings:
    s = _settings(LabelSettings, "labels", config, overrides)
    _require(s.sample >= 0, f"[labels] sample = {s.sample!r} must not be negative")
    _require(s.periods >= 8, f"[labels] periods = {s.periods!r} must be at least 8")
    _require(s.substeps >= 1, f"[labels] substeps = {s.substeps!r} must be at least 1")
    _require(0 < s.kick < 0.1, f"[labels] kick = {s.kick!r} must be in (0, 0.1)")
    _require(0 < s.margin < 0.5, f"[labels] margin = {s.margin!r} must be in (0, 0.5)")
    _require(s.n_v >= 2, f"[labels] n_v = {s.n_v!r} must be at least 2")
    return s
