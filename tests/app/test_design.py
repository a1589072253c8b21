"""Where more runs would discriminate (``calibration/design.py``; issue 28 item 4): the greedy
allocation against its closed form, the rival's difference from the null in closed form, and the
loop's report carrying the design."""

import numpy as np
import pytest

from taichi_shotcrete.calibration.design import allocate, model_difference


def test_allocation_follows_the_noncentrality():
    D = np.array([[2.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
    sd = np.array([[3.0, 10.0]] * 3)
    m = (0.5, 1.0)
    lam = lambda C: sum(D[g, 0] ** 2 / (9.0 / C[g] + 0.25) for g in range(3))
    out = allocate(D, sd, m, check_seeds=1, extra_runs=6)
    assert out["lambda_now"] == pytest.approx(lam([1, 1, 1]), rel=1e-12)
    assert out["lambda_bound"] == pytest.approx(4 / 0.25 + 1 / 0.25, rel=1e-12)
    # the first run goes where D is largest; each run buys no more than the one before; the third
    # group (no difference) gets none; the total is the closed form at the final seeds
    assert out["runs"][0]["group_index"] == 0 and out["runs"][0]["seeds"] == 2
    gains = [r["lambda_gain"] for r in out["runs"]]
    assert all(a >= b - 1e-12 for a, b in zip(gains, gains[1:])) and len(gains) == 6
    assert out["seeds"][2] == 1 and sum(out["seeds"]) == 3 + 6
    assert out["lambda_after"] == pytest.approx(lam(out["seeds"]), rel=1e-12)
    assert out["lambda_now"] < out["lambda_after"] < out["lambda_bound"]
    # no difference anywhere: no run tells the models apart
    none = allocate(np.zeros((3, 2)), sd, m, 2, 5)
    assert none["runs"] == [] and none["lambda_after"] == 0.0


def test_the_rivals_difference_is_what_it_adds_to_the_offset():
    """A residual that is an offset plus half a candidate's signature, within its bounds: the rival
    (candidate + offset) fits it exactly, the null (offset) fits its mean, so their difference is the
    residual less its mean per output."""
    rng = np.random.default_rng(2)
    n = 8
    groups = [
        {"group": k + 1, "aggregate_mm": a, "spray_distance_m": d, "contraction_angle_deg": t}
        for k, (a, d, t) in enumerate([(a, d, t) for a in (15, 5) for d in (0.6, 1.0) for t in (6, 8)])
    ]
    S = rng.normal(size=(n, 2)) * [3.0, 30.0]
    r = 0.5 * S + [1.0, -20.0]
    base_rows = [{"rebound_pct": 0.0, "spray_range_mm": 0.0} for _ in groups]
    meas = [g | {"rebound_pct": x[0], "spray_range_mm": x[1]} for g, x in zip(groups, r)]
    d = model_difference(
        meas, base_rows, None, {"c": {"s": S}}, {"c": {"s": (0.0, 1.0)}}, (1.0, 10.0), "offset", "c"
    )
    np.testing.assert_allclose(d, r - r.mean(axis=0), atol=1e-9)
