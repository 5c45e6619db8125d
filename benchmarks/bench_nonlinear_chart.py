"""Study: convergence of the nonlinear chart's domain areas as the sections are refined.

paper-damped, l in [0.1, 0.3] m: 33 sections (continuation, Floquet, labels) on 2 cores,
then the areas of the bistable and unstable domains from the nested subsets of 5, 9, 17 and
33 sections. Also the wall time of each stage. Results: benchmarks/results/nonlinear_chart.json.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from results_io import write_result

from shimmy_cli import __version__
from shimmy_cli.analysis import branches as cstage
from shimmy_cli.analysis import labels as lstage
from shimmy_cli.cache import cached_compute
from shimmy_cli.config import continuation_settings, hopf_settings, label_settings, load_config, stable_hash
from shimmy_cli.executor import Executor
from shimmy_cli.stages import floquet as fstage

ROOT = Path(__file__).resolve().parents[1]


def main(n_fine=33):
    cfg = load_config(ROOT / "configs" / "paper-damped.toml")
    p = cfg.model
    s = continuation_settings(cfg, n_sections=n_fine, l_min=0.1, l_max=0.3)
    sections = cstage.section_lengths(s)
    ex = Executor(jobs=2, progress=False)
    key = stable_hash([p.as_dict(), s.as_dict(), __version__])  # the stage caches: a rerun only redoes what changed
    t0 = time.perf_counter()
    (branches, orbits, _), _ = cached_compute(
        "bench-continue", key, lambda: cstage.compute_continuation(p, None, s, hopf_settings(cfg), ex)
    )
    t1 = time.perf_counter()
    floquet, _ = cached_compute(
        "bench-floquet", key, lambda: fstage.compute_floquet(p, branches, orbits, s.intervals, s.degree, ex)
    )
    t2 = time.perf_counter()
    labels, chart, checks = lstage.compute_labels(
        p, sections, branches, orbits, floquet, label_settings(cfg), (s.v_min, s.v_max), ex
    )
    t3 = time.perf_counter()
    summary = lstage.summary(labels, checks, branches)
    refinement = []
    for n in (5, 9, 17, 33):
        keep = np.array(sections)[:: (n_fine - 1) // (n - 1)]
        areas = lstage.domain_areas(chart[np.isin(chart["l"], keep)])
        refinement.append(dict(sections=n, bistable_area=round(areas["bistable"], 6), unstable_area=round(areas["unstable"], 6)))
    row = dict(
        config="paper-damped",
        l_range=[0.1, 0.3],
        sections=n_fine,
        branch_points=len(branches),
        wall_s_continuation_2cores=round(t1 - t0, 1),
        wall_s_floquet_2cores=round(t2 - t1, 1),
        wall_s_labels_2cores=round(t3 - t2, 1),
        floquet_topology_disagreements=summary["disagreements"],
        disagreements_at_folds=summary["disagreements_at_folds"],
        simulated_decided=summary["simulated_decided"],
        simulation_agrees_with_topology=summary["simulation_vs_topology"],
        branch_ends_consistent=f"{summary['branch_ends_consistent']}/{summary['branch_ends_checked']}",
        area_units="m/s * m",
        refinement=refinement,
    )
    write_result("nonlinear_chart", row)


if __name__ == "__main__":
    main()
