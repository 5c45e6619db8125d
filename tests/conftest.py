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
