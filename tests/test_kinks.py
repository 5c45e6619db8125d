"""The low-speed lobes of paper-undamped, where the branches have corners (issue: branches that
pass their non-smooth points). Sections l = 0.065 and 0.08 m over 0.12-1.2 m/s."""

import numpy as np
import pandas as pd
import pytest

from shimmy_cli.config import continuation_settings, hopf_settings
from shimmy_cli.executor import Executor
from shimmy_cli.stages import continuation as cstage

SECTIONS = (0.065, 0.08)


@pytest.fixture(scope="module")
def lobes(undamped):
    s = continuation_settings(undamped, caster_lengths=SECTIONS, v_min=0.12, v_max=1.2)
    branches, orbits, _ = cstage.compute_continuation(
        undamped.model, None, s, hopf_settings(undamped), Executor(jobs=2, progress=False)
    )
    return s, branches, orbits


def test_every_branch_runs_hopf_to_hopf_or_to_the_window(lobes):
    s, branches, _ = lobes
    assert not (branches["kind"] == "end").any()
    for (l, bid), b in branches.groupby(["l", "branch_id"]):
        assert b["kind"].iloc[0] == "hopf"
        last = b.iloc[-1]
        assert last["kind"] in ("hopf", "window"), (l, bid, last["kind"])
        if last["kind"] == "window":
            assert not s.v_min <= last["V"] <= s.v_max
    # the corners are passed, not stitched: no two branches end at the same orbit
    ends = branches.groupby(["l", "branch_id"]).tail(1)
    for l, e in ends.groupby("l"):
        pts = e[["V", "psi_max"]].to_numpy()
        d = np.abs(pts[:, None, :] - pts[None, :, :]) / np.array([0.01, 0.001])
        np.fill_diagonal(d[..., 0], np.inf)
        assert not np.any((d[..., 0] < 1) & (d[..., 1] < 1)), l


def test_the_corners_are_recorded(lobes):
    _, branches, _ = lobes
    kinks = branches[branches["kind"] == "kink"]
    assert len(kinks) >= 3 and not kinks["smooth"].any()
    for l in SECTIONS:  # both sections have the corner near psi_max = 0.0205 rad
        at = kinks[kinks["l"] == l]
        assert ((at["psi_max"] > 0.019) & (at["psi_max"] < 0.022)).any(), l
    assert pd.api.types.is_bool_dtype(branches["smooth"])
