"""The loop's statistics, audited (``../shared/LOOP-AUDIT.md``) and mended: the findings of the
old ranking (``rank_candidates``) confirmed on small closed-form residuals, then the nested
out-of-sample comparison (``calibration.compare``) that replaces it, proved on synthetic data
sets made on the field design."""

import numpy as np
import pytest

from taichi_shotcrete.batch.field import read_groups
from taichi_shotcrete.calibration.ranking import _loo, rank_candidates

DESIGN = read_groups()
N = len(DESIGN)
ZERO = [{"rebound_pct": 0.0, "spray_range_mm": 0.0} for _ in DESIGN]
SIGMA = (1.0, 10.0)  # the calibration's stacked units: 1 pp and 10 mm are one unit each


def _data(r):
    return [dict(g) | {"rebound_pct": x[0], "spray_range_mm": x[1]} for g, x in zip(DESIGN, r)]


def _factor(name):
    x = np.array([g[name] for g in DESIGN], dtype=float)
    return (x - x.mean()) / np.ptp(x) * 2  # -1 / +1 on the 2^3 factorial


# --------------------------------------------------------------------------- findings of the audit
def test_finding_1_the_permutation_test_gives_p_1_to_a_pure_offset():
    """A candidate whose signature is the residual itself, +10 pp and +50 mm in every group, is
    fitted at amplitude 1 and gains the whole base error out of sample, yet every permutation of
    its signature over the groups is itself: p = 1 in every noise draw."""
    rng = np.random.default_rng(0)
    sig = np.tile([10.0, 50.0], (N, 1))
    for _ in range(3):
        r = sig + rng.normal(size=(N, 2)) * [0.3, 3.0]
        c = rank_candidates(_data(r), ZERO, np.zeros((2 * N, 0)), {"offset": {"s": sig}}, permutations=100)[0]
        assert c["amplitudes"]["s"] == pytest.approx(1.0, abs=0.05)
        assert c["gain"] > 0.9 * c["base_loo_score"]
        assert c["p_value"] == 1.0 and not c["helps"]


def _field_like_signatures():
    """Candidates made of an offset and a pattern over the factors (as the field's ITZ and bond on
    impact are: 97 % and 89 % "mean + main effects"), none of them a pure offset."""
    a, d, t = _factor("aggregate_mm"), _factor("spray_distance_m"), _factor("contraction_angle_deg")
    return {
        "size": {"s": np.column_stack([6 + 5 * a, 20 + 30 * a])},
        "distance": {"s": np.column_stack([4 + 3 * d, -40 * d])},
        "angle": {"s": np.column_stack([2 + 2 * t * (a + 1), 30 * t])},
    }


def test_finding_2_two_free_constants_beat_every_candidate_on_an_offset():
    """The residual is an offset (+8 pp, +60 mm) plus noise: the per-output offset, two free
    constants, predicts the held-out group better than any candidate (each fitted out of sample
    by ``rank_candidates``' own leave-one-group-out), in every one of 20 data sets."""
    rng = np.random.default_rng(1)
    sigs = _field_like_signatures()
    offset_cols = np.kron(np.eye(2), np.ones((N, 1)))  # stacked (rebound, range/10): one column per output
    worse = 0
    for _ in range(20):
        r = np.array([8.0, 60.0]) + rng.normal(size=(N, 2)) * SIGMA
        ranked = rank_candidates(_data(r), ZERO, np.zeros((2 * N, 0)), sigs, permutations=0)
        rs = np.concatenate([r[:, 0], r[:, 1] / 10.0])
        off_score, _ = _loo(rs, offset_cols, N)
        worse += all(c["loo_score"] > off_score for c in ranked)
    assert worse == 20


def test_finding_4_the_choice_of_the_effect_is_not_nested():
    """On pure noise no fixed candidate predicts a held-out group better than nothing (the mean
    out-of-sample gain of each is below 0), but the winner's reported gain, the best of four
    chosen with every group in view, is above 0 on average: the choice is made outside the
    leave-one-group-out, so its score is optimistic."""
    rng = np.random.default_rng(2)
    sigs = {k: {"s": rng.normal(size=(N, 2)) * SIGMA} for k in "abcd"}
    best, each = [], {k: [] for k in sigs}
    for _ in range(300):
        r = rng.normal(size=(N, 2)) * SIGMA
        ranked = rank_candidates(_data(r), ZERO, np.zeros((2 * N, 0)), sigs, permutations=0)
        best.append(max(c["gain"] for c in ranked))
        for c in ranked:
            each[c["name"]].append(c["gain"])
    se = np.std(best, ddof=1) / np.sqrt(len(best))
    assert np.mean(best) > 3 * se
    assert all(np.mean(g) < 0 for g in each.values())
