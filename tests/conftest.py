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
    from shimmy_cli.config import continuation_settings, fold_curve_settings, hopf_settings
    from shimmy_cli.executor import Executor
    from shimmy_cli.stages import continuation as cont_stage
    from shimmy_cli.stages import fold_curves as fold_stage

    p = damped.model
    s = continuation_settings(damped, caster_lengths=DAMPED_SECTIONS)
    ex = Executor(jobs=2, progress=False)
    branches, orbits, folds = cont_stage.compute_continuation(p, None, s, hopf_settings(damped), ex)
    curves, notes = fold_stage.compute_fold_curves(p, branches, orbits, s, fold_curve_settings(damped), ex)
    return s, branches, orbits, folds, curves, notes
