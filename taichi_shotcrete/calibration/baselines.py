"""What a calibrated model is measured against besides the data: a 4-parameter linear
regression on the design factors (in sample and leave one group out) and the paper's own PFC3D
values (Table 5)."""

from __future__ import annotations

import numpy as np

from ..batch.field import read_groups
from ..config import package_data


# --------------------------------------------------------------------------- baselines
def regression_mae(groups: list[dict]) -> dict:
    """The 4-parameter linear regression (intercept, aggregate, distance, angle) fitted to
    the measured data: in-sample and leave-one-group-out MAE of rebound and range."""
    X = np.array(
        [[1.0, g["aggregate_mm"], g["spray_distance_m"], g["contraction_angle_deg"]] for g in groups]
    )
    out = {}
    for key, name in (("rebound_pct", "rebound_pp"), ("spray_range_mm", "range_mm")):
        y = np.array([g[key] for g in groups])
        coef, *_ = np.linalg.lstsq(X, y, rcond=None)
        out[f"in_sample_{name}"] = float(np.abs(X @ coef - y).mean())
        loo = []
        for k in range(len(y)):
            m = np.arange(len(y)) != k
            c, *_ = np.linalg.lstsq(X[m], y[m], rcond=None)
            loo.append(abs(X[k] @ c - y[k]))
        out[f"loo_{name}"] = float(np.mean(loo))
    return out


def paper_mae(groups: list[dict]) -> dict | None:
    """MAE of the paper's own PFC3D values (Table 5) against the data, where the data's
    design points are the paper's groups (None otherwise)."""
    paper = read_groups(package_data("paper_simulation.csv"))
    key = lambda g: (
        round(g["aggregate_mm"], 6),
        round(g["spray_distance_m"], 6),
        round(g["contraction_angle_deg"], 6),
    )
    pmap = {key(p): p for p in paper}
    if not all(key(g) in pmap for g in groups):
        return None
    return {
        "in_sample_rebound_pp": float(
            np.mean([abs(pmap[key(g)]["rebound_pct"] - g["rebound_pct"]) for g in groups])
        ),
        "in_sample_range_mm": float(
            np.mean([abs(pmap[key(g)]["spray_range_mm"] - g["spray_range_mm"]) for g in groups])
        ),
        "per_group": {g["group"]: pmap[key(g)] for g in groups},
    }
