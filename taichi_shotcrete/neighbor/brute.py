"""Brute-force pair search (numpy), the oracle the grid is tested against."""

from __future__ import annotations

import numpy as np


def brute_force_pairs(x: np.ndarray, r: np.ndarray, skin: float, active=None) -> np.ndarray:
    """All pairs (i < j) with |x_i - x_j| < R_i + R_j + skin, sorted, as a (P, 2) array."""
    x = np.asarray(x, float)
    r = np.asarray(r, float)
    idx = np.arange(len(x)) if active is None else np.flatnonzero(active)
    out = []
    for a in range(len(idx)):
        i = idx[a]
        rest = idx[a + 1 :]
        d2 = ((x[rest] - x[i]) ** 2).sum(1)
        reach = r[rest] + r[i] + skin
        for j in rest[d2 < reach**2]:
            out.append((i, j))
    if not out:
        return np.zeros((0, 2), dtype=np.int64)
    a = np.array(out, dtype=np.int64)
    return a[np.lexsort((a[:, 1], a[:, 0]))]
