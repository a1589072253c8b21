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


# --------------------------------------------------------------------------- the nested comparison
FACTORS = np.array(
    [[g[k] for k in ("aggregate_mm", "spray_distance_m", "contraction_angle_deg")] for g in DESIGN]
)


def closed_form_signatures():
    """Every candidate's signature on the field design from the tests' closed-form stand-in
    (``test_loop.fake_run``) at its base truth, run as the loop runs them (``signature_values``),
    and the plausible range of each amplitude (``amplitude_bounds``)."""
    from test_loop import BASE_TRUTH, fake_run

    from taichi_shotcrete.batch.field import group_config
    from taichi_shotcrete.calibration.candidates import CANDIDATES
    from taichi_shotcrete.calibration.compare import amplitude_bounds
    from taichi_shotcrete.calibration.ranking import signature_values
    from taichi_shotcrete.shotcrete.settings import preset

    base = preset("quick").with_settings(BASE_TRUTH)

    def val(cfg):
        r = fake_run(cfg.as_dict(), 1, "cpu")
        return np.array([r["rebound_pct"], r["spray_range_mm"]])

    sigs, bounds = {}, {}
    for name, c in CANDIDATES.items():
        ends = signature_values(c)
        sigs[name] = {}
        for s in c.ranges:
            per = {
                v: np.array(
                    [
                        val(group_config(base, g).with_settings({s: v})) - val(group_config(base, g))
                        for g in DESIGN
                    ]
                )
                for v in ends[s]
            }
            sigs[name][s] = next(iter(per.values())) if len(per) == 1 else per[max(per)] - per[min(per)]
        bounds[name] = amplitude_bounds(c, {s: ends[s] for s in c.ranges})
    return sigs, bounds


def test_bounded_least_squares_is_exact():
    """``_solve`` against scipy's lsq_linear on random problems with two bounded columns, one of
    them one-sided: the same least squared error (to 1e-9) for every row at once."""
    from scipy.optimize import lsq_linear

    from taichi_shotcrete.calibration.compare import _solve

    rng = np.random.default_rng(5)
    A = rng.normal(size=(14, 5))
    lo = np.array([-np.inf, -np.inf, -np.inf, 0.0, -0.3])
    hi = np.array([np.inf, np.inf, np.inf, np.inf, 0.4])
    R = rng.normal(size=(40, 16)) * 3
    train, test = np.arange(14), np.array([14, 15])
    Af = np.vstack([A, rng.normal(size=(2, 5))])
    pred, obj, x = _solve(Af, lo, hi, R, train, test, coef=True)
    active = 0
    for i in range(len(R)):
        ref = lsq_linear(A, R[i, :14], bounds=(lo, hi), method="bvls", tol=1e-12)
        assert obj[i] == pytest.approx(2 * ref.cost, rel=1e-9, abs=1e-9)
        assert np.all(x[i] >= lo - 1e-9) and np.all(x[i] <= hi + 1e-9)
        assert pred[i] == pytest.approx(Af[14:] @ x[i])
        active += bool(np.any(np.isclose(x[i], lo) | np.isclose(x[i], hi)))
    assert 10 < active < 40  # the bounds bind in some rows, not in all
    from taichi_shotcrete.calibration.ranking import _box_fit  # the ranking's one-vector version

    for i in range(len(R)):
        y = _box_fit(A, R[i, :14], (lo, hi))
        assert ((R[i, :14] - A @ y) ** 2).sum() == pytest.approx(obj[i], rel=1e-9, abs=1e-9)


def test_an_offset_is_credited_to_the_discrepancy_and_a_planted_effect_to_its_candidate():
    """Offset residual (+5 pp, +50 mm, noise 1 pp / 10 mm): the offset model's leave-one-group-out
    score is far below the base model's, no candidate is accepted.  The same plus the ITZ at its
    strongest plausible amplitude: the ITZ is accepted, chosen in every fold, its amplitude inside
    its range, its nested gain several standard errors above the offset's."""
    from taichi_shotcrete.calibration.compare import compare_models

    sigs, bounds = closed_form_signatures()
    rng = np.random.default_rng(11)
    off = np.tile([5.0, 50.0], (N, 1))
    r = off + rng.normal(size=(N, 2)) * SIGMA
    rep = compare_models(r, SIGMA, FACTORS, signatures=sigs, bounds=bounds, permutations=199)
    m = rep["models"]
    assert m["offset"]["loo_score"] < 0.3 * m["base"]["loo_score"]
    assert rep["accepted"] is None and rep["null_model"] == "offset"
    assert rep["nested"]["gain"] <= rep["nested"]["gain_se"]
    r2 = r + sigs["itz"]["itz_bond_scale"] * bounds["itz"]["itz_bond_scale"][1]
    rep2 = compare_models(r2, SIGMA, FACTORS, signatures=sigs, bounds=bounds, permutations=199)
    assert rep2["accepted"] == "itz" and rep2["nested"]["choice_stability"] == 1.0
    assert rep2["nested"]["gain"] > 3 * rep2["nested"]["gain_se"] > 0
    assert rep2["familywise"]["adjusted_p"]["itz"] < 0.01
    lo, hi = bounds["itz"]["itz_bond_scale"]
    assert lo <= rep2["choice_amplitudes"]["itz_bond_scale"] <= hi


def test_the_nested_score_of_the_choice_is_not_optimistic():
    """Finding 4 mended: on the pure-noise data sets of the finding-4 test (four noise candidates,
    no base parameters), the winner's plain leave-one-group-out gain over the null is above 0 on
    average (optimistic), the nested gain of the same choice is not."""
    from taichi_shotcrete.calibration.compare import Comparison

    rng = np.random.default_rng(2)
    sigs = {k: {"s": rng.normal(size=(N, 2)) * SIGMA} for k in "abcd"}
    cmp = Comparison(FACTORS, SIGMA, signatures=sigs, null="none")
    R = cmp.units(rng.normal(size=(300, N, 2)) * SIGMA)
    plain = cmp.gains(R).max(axis=0)
    err_null = cmp.loo(cmp.null, R).mean(axis=1)
    nested = err_null - cmp.nested(R)[0].mean(axis=1)
    se = lambda x: np.std(x, ddof=1) / np.sqrt(len(x))
    assert plain.mean() > 3 * se(plain)
    assert nested.mean() < 0 and nested.mean() < plain.mean() - 3 * se(plain - nested)


def test_synthetic_proof_false_effects_at_most_5_percent_and_strong_effects_traced():
    """The proof on the field design without the simulator (noise 1 pp / 10 mm, 200 data sets a
    case, 199 permutations): pure noise and an offset-only discrepancy add an effect in at most
    5 % of the data sets, and so does the offset plus main effects of the factors (a trend no
    candidate was made from, which the gate against the offset + linear discrepancy stops); a
    pattern outside every model's span adds none in 95 %; each candidate
    planted at its strongest plausible amplitude (plus the offset) is traced right in most data
    sets (all but the cushion, whose signature beyond an offset is near the noise: reported)."""
    from taichi_shotcrete.calibration.nested_proof import nested_proof, proof_table, wilson

    sigs, bounds = closed_form_signatures()
    strong = {k: v for k, v in sigs.items() if k != "cushion"}
    trend = [[1.5, 15.0], [1.5, 15.0], [0.7, 7.0]]  # pp, mm per half-range of size, distance, angle
    rep = nested_proof(
        FACTORS,
        SIGMA,
        strong,
        {k: bounds[k] for k in strong},
        datasets=200,
        planted_datasets=100,
        permutations=199,
        trend=trend,
    )
    rows = {r["true"]: r for r in rep["rows"]}
    for case in ("noise", "offset", "trend"):
        assert rows[case]["datasets"] == 200 and rows[case]["false_effect_share"] <= 0.05, rows[case]
    assert rows["discrepancy"]["share_right"] >= 0.95
    for name in strong:
        assert rows[name]["share_right"] > 0.8, rows[name]
    lo, hi = rows["noise"]["false_effect_ci95"]
    assert lo <= rows["noise"]["false_effect_share"] <= hi
    assert wilson(5, 100) == pytest.approx((0.02154, 0.11175), abs=1e-4)  # the textbook value
    assert "| noise |" in proof_table(rep)


def test_amplitude_bounds_reach_each_end_s_own_measured_effect():
    """One-ended settings: 0..1 (the signature is the plausible extreme).  Two-ended, linear
    response (cushion bond, off 1 in 0.2..2): (0.2 - 1) / 1.8 .. (2 - 1) / 1.8.  Two-ended, acting
    below off only (no change at 2): -1 .. 0, so the full weak-wall effect is reachable, which the
    linear values would cap at -0.44."""
    from taichi_shotcrete.calibration.candidates import CANDIDATES
    from taichi_shotcrete.calibration.compare import amplitude_bounds

    pat = np.column_stack([1 / np.array([g["spray_distance_m"] for g in DESIGN]), np.zeros(N)])
    c = CANDIDATES["cushion"]
    linear = {
        "cushion_wall_bond_scale": {0.2: 2.4 * pat, 2.0: -3.0 * pat},
        "cushion_wall_damping_scale": (0.5, 1.5),
    }
    b = amplitude_bounds(c, linear)
    assert b["cushion_wall_bond_scale"] == pytest.approx((-0.8 / 1.8, 1.0 / 1.8))
    assert b["cushion_wall_damping_scale"] == pytest.approx((-0.5, 0.5))
    one_side = {
        "cushion_wall_bond_scale": {0.2: 4.8 * pat, 2.0: 0.0 * pat},
        "cushion_wall_damping_scale": (0.5, 1.5),
    }
    assert amplitude_bounds(c, one_side)["cushion_wall_bond_scale"] == pytest.approx((-1.0, 0.0))
    assert amplitude_bounds(CANDIDATES["itz"], {"itz_bond_scale": (0.2,)})["itz_bond_scale"] == pytest.approx(
        (0, 1)
    )


def test_field_residual_rebuilt_from_the_published_tables_is_an_offset():
    """The default-preset field residual and the four one-seed signatures as published in
    docs/results/2026-12-17-default-loop-four-candidates.md (no J: not stored), at the loop's sigma
    (1.83 pp, 98 mm): the audit's rebuild to the hundredth (base 3.10 sigma, two free constants
    0.85, bond on impact 1.27, bond on impact over the offset -0.14 +- 0.14), and nothing accepted."""
    from taichi_shotcrete.calibration.compare import compare_models

    r = [[12.52, 49], [11.24, 0], [9.63, 25], [8.76, -73], [14.09, 53], [12.63, 43], [8.82, 4], [7.26, -65]]
    sig = {
        "air_jet": [
            [0.76, -9],
            [0.66, -407],
            [0.48, -21],
            [-5.86, 24],
            [-0.26, -20],
            [-0.35, -56],
            [0.19, -54],
            [-0.68, -147],
        ],
        "itz": [
            [29.36, 93],
            [45.43, -139],
            [32.51, 172],
            [45.21, -49],
            [3.49, 2],
            [4.12, 2],
            [3.80, -10],
            [4.36, 15],
        ],
        "bond_on_impact": [
            [16.20, 48],
            [17.22, -241],
            [19.21, 182],
            [30.65, 352],
            [29.40, 64],
            [24.72, 168],
            [10.86, 141],
            [15.55, 251],
        ],
        "rolling_resistance": [
            [0.00, 89],
            [0.91, 178],
            [-0.09, 277],
            [11.31, 60],
            [-0.47, 28],
            [-0.70, 43],
            [-0.25, 51],
            [-0.11, 136],
        ],
    }
    sigs = {k: {"s": np.array(v, dtype=float)} for k, v in sig.items()}
    rep = compare_models(
        np.array(r, float),
        (1.83, 98.0),
        FACTORS,
        signatures=sigs,
        bounds={k: {"s": (0.0, 1.0)} for k in sig},
        permutations=999,
    )
    m = rep["models"]
    assert m["base"]["loo_score"] == pytest.approx(3.10, abs=0.005)
    assert m["offset"]["loo_score"] == pytest.approx(0.85, abs=0.005)
    assert m["bond_on_impact"]["loo_score"] == pytest.approx(1.27, abs=0.005)
    boi = m["bond_on_impact+offset"]
    assert boi["gain_over_null"] == pytest.approx(-0.14, abs=0.005) and boi["gain_se"] == pytest.approx(
        0.14, abs=0.005
    )
    assert rep["accepted"] is None and rep["nested"]["gain"] < 0
    assert all(p > 0.5 for p in rep["familywise"]["adjusted_p"].values())
    # an offset no candidate's pattern beats; none alone (no free constant, amplitude within its range)
    # predicts it within a standard error of the offset: bond on impact comes nearest, -0.42 +- 0.39
    assert rep["as_good_as_the_null_alone"] == []
    assert m["bond_on_impact"]["gain_over_null"] == pytest.approx(-0.42, abs=0.005)
    assert rep["summary"].startswith("no candidate's pattern beats a free offset")


def test_a_sigma_per_group_weighs_each_group_by_its_own_noise():
    """sigma per group and output (e.g. per aggregate class: the 15 mm groups scatter more): a
    model without a discrepancy scores as the residual and signatures divided by it do at sigma 1;
    the offset stays a constant in pp and mm (not in sigma), so a pure physical offset is predicted
    exactly whatever the sigmas."""
    from taichi_shotcrete.calibration.compare import compare_models

    rng = np.random.default_rng(9)
    s = np.where(FACTORS[:, :1] > 10, [[3.0, 60.0]], [[0.5, 25.0]])
    r = rng.normal(size=(N, 2)) * s + [4.0, 30.0]
    sigs = {"a": {"x": rng.normal(size=(N, 2)) * s}, "b": {"y": rng.normal(size=(N, 2)) * s}}
    bounds = {"a": {"x": (0.0, 1.0)}, "b": {"y": (-0.5, 0.5)}}
    got = compare_models(r, s, FACTORS, signatures=sigs, bounds=bounds, permutations=99)
    scaled = {k: {st: v / s for st, v in d.items()} for k, d in sigs.items()}
    ref = compare_models(r / s, (1.0, 1.0), FACTORS, signatures=scaled, bounds=bounds, permutations=99)
    for m in ("base", "a", "b"):
        assert got["models"][m]["loo_score"] == pytest.approx(ref["models"][m]["loo_score"], rel=1e-9)
    assert got["models"]["offset"]["loo_score"] != pytest.approx(
        ref["models"]["offset"]["loo_score"], rel=1e-3
    )
    flat = compare_models(
        np.tile([4.0, 30.0], (N, 1)), s, FACTORS, signatures=sigs, bounds=bounds, permutations=9
    )
    assert flat["models"]["offset"]["loo_score"] == pytest.approx(0.0, abs=1e-9)
    assert flat["models"]["base"]["loo_score"] == pytest.approx(np.mean(np.abs([4.0, 30.0] / s)), rel=1e-9)


def test_finding_1_mended_an_offset_shaped_cause_is_named_not_credited():
    """The residual and a candidate are the same +10 pp / +50 mm in every group (plus noise): no
    pattern tells the candidate from a free offset, so it is not accepted, but the report names it
    among those that make the offset within their plausible range (a candidate of half that size
    at most, bounded to 0..0.5, cannot)."""
    from taichi_shotcrete.calibration.compare import compare_models

    rng = np.random.default_rng(0)
    sig = np.tile([10.0, 50.0], (N, 1))
    r = sig + rng.normal(size=(N, 2)) * [0.3, 3.0]
    sigs = {"flat": {"s": sig}, "small": {"s": sig.copy()}}
    rep = compare_models(
        r, (0.3, 3.0), FACTORS, signatures=sigs, bounds={"flat": {"s": (0, 1)}, "small": {"s": (0, 0.5)}}
    )
    assert rep["accepted"] is None and rep["as_good_as_the_null_alone"] == ["flat"]
    assert "as well as the offset: flat" in rep["summary"]


def test_the_gain_per_output_averages_to_the_gain():
    """``gain_by_output`` (the rebound's and the range's paired gains over the null, in sigma)
    averages to the gain of both outputs, for every model and for the nested selection, whose
    per-output errors (``nested_outputs``) are the selection's errors split by output."""
    from taichi_shotcrete.calibration.compare import Comparison, compare_models

    F = [[g[f] for f in ("aggregate_mm", "spray_distance_m", "contraction_angle_deg")] for g in DESIGN]
    sigs = _field_like_signatures()
    rng = np.random.default_rng(5)
    r = np.tile([5.0, 40.0], (N, 1)) + 0.8 * sigs["size"]["s"] + rng.normal(size=(N, 2)) * [1.0, 10.0]
    rep = compare_models(r, SIGMA, F, signatures=sigs, permutations=49)
    for m in list(rep["models"].values()) + [rep["nested"]]:
        by = m["gain_by_output"]
        gain = m["gain_over_null"] if "gain_over_null" in m else m["gain"]
        assert (by["rebound_pp"]["gain"] + by["range_mm"]["gain"]) / 2 == pytest.approx(gain, abs=1e-12)
    cmp = Comparison(F, SIGMA, signatures=sigs)
    R = cmp.units(np.stack([r, r[::-1]]))
    err, choice = cmp.nested(R)
    assert cmp.nested_outputs(R, choice).mean(axis=2) == pytest.approx(err, abs=1e-12)


def test_foreign_pattern_where_the_models_span_every_pattern():
    """Real signatures span the design: 6 candidates with 8 settings, the base's 2 sensitivities,
    the offset and the linear trend are 18 columns on 16 values. The discrepancy no candidate can
    make is then the pattern outside the generic span of which the largest share one candidate's
    model explains is least: here under 2 %, where a random pattern's is over 30 %; it is scaled
    to 3 sigma and orthogonal to the generic discrepancies."""
    from taichi_shotcrete.calibration.compare import Comparison
    from taichi_shotcrete.calibration.nested_proof import explained_share, foreign_pattern

    rng = np.random.default_rng(0)
    names = {"a": ["s"], "b": ["s", "t"], "c": ["s"], "d": ["s"], "e": ["s", "t"], "f": ["s"]}
    sigs = {k: {s: rng.normal(size=(8, 2)) for s in v} for k, v in names.items()}
    bounds = {k: {s: (-1.0, 1.0) for s in v} for k, v in names.items()}
    cmp = Comparison(FACTORS, (1.0, 10.0), rng.normal(size=(16, 2)), sigs, bounds, "offset")
    A = np.column_stack([m[0] for m in cmp.models.values()])
    assert np.linalg.matrix_rank(A) == 16  # every pattern is in the span of the models together
    p = foreign_pattern(cmp)
    assert np.abs(p / [1.0, 10.0]).max() == pytest.approx(3.0)
    assert explained_share(cmp, p) < 0.02
    assert explained_share(cmp, rng.normal(size=(8, 2)) * [1.0, 10.0]) > 0.3
    v = np.concatenate([p[:, 0], p[:, 1] / 10.0])
    G = cmp.models["offset+linear"][0]
    assert np.abs(G.T @ v).max() < 1e-8 * np.abs(v).max() * np.abs(G).max()
