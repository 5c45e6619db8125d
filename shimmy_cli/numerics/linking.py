"""Joining points of neighbouring sections into curves by greedy nearest matching (generic)."""

from __future__ import annotations

import numpy as np


def link_nearest(section: np.ndarray, cost) -> np.ndarray:
    """Curve ids for points grouped by `section` (e.g. caster length), sections in ascending
    order: each point continues the curve whose last point is nearest, cheapest pairs first.

    cost(row, last_row) -> float, or None where the two cannot be on one curve. A point left
    unmatched starts a new curve. Returns an id per point.
    """
    section = np.asarray(section)
    ids = np.full(section.size, -1)
    active: dict[int, int] = {}  # curve id -> row of its last point
    next_id = 0
    for value in np.sort(np.unique(section)):
        rows = np.flatnonzero(section == value)
        pairs = []
        for row in rows:
            for cid, last in active.items():
                c = cost(row, last)
                if c is not None:
                    pairs.append((c, row, cid))
        new_active, used_rows, used_ids = {}, set(), set()
        for _, row, cid in sorted(pairs):
            if row in used_rows or cid in used_ids:
                continue
            ids[row] = cid
            new_active[cid] = row
            used_rows.add(row)
            used_ids.add(cid)
        for row in rows:
            if row not in used_rows:
                ids[row] = next_id
                new_active[next_id] = row
                next_id += 1
        active = new_active
    return ids
