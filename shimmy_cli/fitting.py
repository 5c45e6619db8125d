"""`shimmy fit`: the free parameters fitted to treadmill measurements (`analysis.fit`), cached
on the config, the settings and the measurement file's content, and written to the output
folder: fit.parquet, fit_residuals.parquet, fit_correlation.parquet, fit_curve.parquet (the
onset against l, start and fitted), fitted.toml (the start
config with the estimates, ready for every other command) and fit.png (PDF, SVG with --formats). docs/methods/fit.md."""

from __future__ import annotations

import re
from pathlib import Path

from . import store
from .cache import cached_compute
from .config import Config, FitSettings, base_model, continuation_settings, file_hash, hopf_settings
from .figure_formats import DEFAULT_FORMATS
from .measurements import amplitude_table, measured_table
from .provenance import metadata


def run_fit(config: Config, s: FitSettings, folder, use_cache=True, report=None, formats=DEFAULT_FORMATS, executor=None):
    """(FitResult, the paths written). report(message): progress lines; formats: the fit
    figure's; executor: where each evaluation's caster lengths are solved (None: here)."""
    from .analysis.fit import fit_parameters

    base = base_model(config.model)
    bounds = s.free_bounds(base)
    measured, amplitudes = measured_table(s), amplitude_table(s)
    cont, hopf = continuation_settings(config), hopf_settings(config)
    settings = s.as_dict() | {"bounds": {k: list(v) for k, v in bounds.items()}}
    files = ("measurements", "amplitudes")
    hashed = {k: v for k, v in settings.items() if k not in files} | dict(continuation=cont.as_dict(), hopf=hopf.as_dict())
    content = file_hash(s.measurements) + (file_hash(s.amplitudes) if s.amplitudes else "")
    meta = metadata("fit", config, settings, hashed=hashed, content=content)

    def compute():
        return fit_parameters(
            base,
            measured,
            s.free,
            bounds,
            cont,
            hopf,
            starts=s.starts,
            seed=s.seed,
            units=base.UNITS,
            progress=report,
            amplitudes=amplitudes,
            profile=s.profile,
            executor=executor,
        )

    result, _ = cached_compute("fit", meta["input_hash"], compute, use_cache)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [
        store.write_table(result.parameters, folder / "fit.parquet", meta),
        store.write_table(result.residuals, folder / "fit_residuals.parquet", meta),
        store.write_table(result.correlation, folder / "fit_correlation.parquet", meta),
        store.write_table(result.curve, folder / "fit_curve.parquet", meta),
    ]
    fitted = folder / "fitted.toml"
    with store.atomic_path(fitted) as tmp:
        Path(tmp).write_text(fitted_config(Path(config.path).read_text(), result.estimates, config.name, meta["input_hash"]))
    paths.append(fitted)
    from .plotting import fit_figure

    paths += store.save_figure(fit_figure(result, config.name), folder / "fit", formats)
    return result, paths


_KEY = re.compile(r"^(\s*)([A-Za-z_][A-Za-z0-9_]*)(\s*=\s*)([^#\n]*?)(\s*(#.*)?)$")


def fitted_config(text: str, estimates: dict, name: str, input_hash: str) -> str:
    """The config text with the [model] values of `estimates` replaced (comments and the other
    tables kept, each changed line marked), and a header saying where it came from."""
    out, table, done = [], None, set()
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("[") and stripped.endswith("]"):
            table = stripped.strip("[]").strip()
        m = _KEY.match(line)
        if table == "model" and m and m.group(2) in estimates:
            key = m.group(2)
            line = f"{m.group(1)}{key}{m.group(3)}{estimates[key]!r}    # fitted by shimmy fit (was {m.group(4).strip()})"
            done.add(key)
        out.append(line)
    missing = set(estimates) - done
    if missing:
        at = next((i for i, ln in enumerate(out) if ln.strip() == "[model]"), None)
        extra = [f"{k} = {estimates[k]!r}    # fitted by shimmy fit" for k in sorted(missing)]
        out = out[: at + 1] + extra + out[at + 1 :] if at is not None else ["[model]", *extra, *out]
    header = f"# {name} with the parameters fitted by `shimmy fit` (fit.parquet, input hash {input_hash})."
    return "\n".join([header, *out]) + "\n"
