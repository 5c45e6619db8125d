import sys
from pathlib import Path

import pytest

from shimmy_cli.config import load_config

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))  # for oracles.py


@pytest.fixture(scope="session")
def undamped():
    return load_config(ROOT / "configs" / "paper-undamped.toml")


@pytest.fixture(scope="session")
def damped():
    return load_config(ROOT / "configs" / "paper-damped.toml")


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path, monkeypatch):
    """Each test gets its own joblib cache, so no test is served by another's results."""
    monkeypatch.setenv("SHIMMY_CACHE_DIR", str(tmp_path / "cache"))


DAMPED_SECTIONS = (0.15, 0.2, 0.25)


@pytest.fixture(scope="session")
def damped_fold_curves(damped):
    """paper-damped at three sections: (continuation settings, branches, orbits, folds, fold
    curves, notes), shared by the fold-curve and domain tests (a minute of work)."""
    from shimmy_cli.analysis import branches as cont_stage
    from shimmy_cli.analysis import fold_curves as fold_stage
    from shimmy_cli.config import continuation_settings, fold_curve_settings, hopf_settings
    from shimmy_cli.executor import Executor

    p = damped.model
    s = continuation_settings(damped, caster_lengths=DAMPED_SECTIONS)
    ex = Executor(jobs=2, progress=False)
    branches, orbits, folds = cont_stage.compute_continuation(p, None, s, hopf_settings(damped), ex)
    curves, notes = fold_stage.compute_fold_curves(p, branches, orbits, s, fold_curve_settings(damped), ex)
    return s, branches, orbits, folds, curves, notes


@pytest.fixture(scope="session")
def damped_window_hopf_curves(damped):
    """The curves stage's tables (hopf_curves, codim2, chart_check) of paper-damped in
    V ∈ [0.3, 1.6] m/s, l ∈ [0.1, 0.3] m, checked against no chart (shared by the fold-curve and
    domain tests)."""
    import pandas as pd

    from shimmy_cli.config import chart_settings, curve_settings, hopf_settings
    from shimmy_cli.executor import Executor
    from shimmy_cli.stages import curves as curves_stage

    window = curve_settings(damped, v_min=0.3, v_max=1.6, l_min=0.1, l_max=0.3)
    chart = chart_settings(damped, n_l=2, l_min=0.1).as_dict()  # the chart check's levels: the window's edges only
    no_boundaries = pd.DataFrame(columns=["l", "V", "V_exact", "omega_exact", "rel_error"])
    return curves_stage.compute_curves(
        damped.model, window, chart, no_boundaries, hopf_settings(damped), Executor(jobs=2, progress=False)
    )
