"""The noise the loop's comparison uses (``calibration/noise.py``; issue 28 item 2, the audit's
finding 7 "the noise is two runs"): a seed sd per aggregate class from every stored run at the fit,
robust to one wild pair, with the measurement sd in quadrature."""

import math

import numpy as np
import pytest

from taichi_shotcrete.batch.executor import Job, write_json
from taichi_shotcrete.batch.field import fitted_config, read_groups
from taichi_shotcrete.calibration.noise import class_noise, robust_sd, runs_at_fit
from taichi_shotcrete.calibration.residual import replicate_seed_se
from taichi_shotcrete.shotcrete.settings import preset

DESIGN = read_groups()
FIT = {"bond_strength_scale": 15.0, "friction_scale": 1.2}
# the audit's default-preset pairs (check seed 1, signature seed 2): group 4's rebound pair
# 0.36 vs 7.54 % and group 2's range pair 231 vs 615 mm; the other seven pairs near 0.2 pp, 21 mm
D_REBOUND = {1: 0.30, 2: 0.25, 3: 0.35, 4: 7.18, 5: 0.20, 6: 0.30, 7: 0.25, 8: 0.28}
D_RANGE = {1: 30.0, 2: 384.0, 3: 25.0, 4: 35.0, 5: 28.0, 6: 20.0, 7: 32.0, 8: 26.0}


def _audit_store(tmp_path):
    store = tmp_path / "runs"
    store.mkdir()
    base = preset("quick")
    for g in DESIGN:
        cfg = fitted_config(base, g, FIT).as_dict()
        lo = {
            "rebound_pct": 0.36 if g["group"] == 4 else 8.0,
            "spray_range_mm": 231.0 if g["group"] == 2 else 220,
        }
        for sd, sign in ((1, 0.0), (2, 1.0)):
            res = {
                "rebound_pct": lo["rebound_pct"] + sign * D_REBOUND[g["group"]],
                "spray_range_mm": lo["spray_range_mm"] + sign * D_RANGE[g["group"]],
            }
            write_json(store / f"{Job(cfg, sd, 'cpu').key}.json", res)
    return base, store


def test_one_pair_no_longer_sets_every_groups_sigma(tmp_path):
    """The old estimate (``replicate_seed_se``: the mean of the 8 pairs' variances) takes 99 % of its
    rebound variance from group 4's pair and 96 % of its range variance from group 2's, and gives
    every group the same 1.80 pp and 98 mm (the audit's figures), also a 5 mm group whose own pairs
    differ by 0.2-0.3 pp.  Per aggregate class, robust: the groups of a class share one sigma, the
    5 mm class's from its own runs (0.28 pp, 28 mm), the 15 mm class's hardly moved by its one wild
    pair (0.34 pp, 34 mm: the median of four pairs), the classical pooled sd reported beside it."""
    base, store = _audit_store(tmp_path)
    old = replicate_seed_se(DESIGN, base, {"design": {"check_seeds": 1}, "fitted": FIT}, 1, "cpu", store)
    v_rb = np.array([d**2 / 2 for d in D_REBOUND.values()])
    v_rg = np.array([d**2 / 2 for d in D_RANGE.values()])
    assert old == pytest.approx([math.sqrt(v_rb.mean()), math.sqrt(v_rg.mean())], rel=1e-9)
    assert v_rb[3] / v_rb.sum() > 0.98 and v_rg[1] / v_rg.sum() > 0.96
    assert old == pytest.approx([1.80, 97.8], abs=0.05)

    runs = runs_at_fit(DESIGN, base, FIT, 2, "cpu", store)
    assert all(r.shape == (2, 2) for r in runs.values())
    nz = class_noise(DESIGN, runs, check_seeds=1, measurement_sd=(0.3, 3.0))
    sig = np.array(nz["sigma"])
    cls = np.array([g["aggregate_mm"] for g in DESIGN])
    for c in (5.0, 15.0):
        assert np.ptp(sig[cls == c], axis=0) == pytest.approx([0.0, 0.0], abs=0)
    five = nz["classes"]["5"]["seed_sd"]
    want5 = (
        np.median([[D_REBOUND[g], D_RANGE[g]] for g in (5, 6, 7, 8)], axis=0)
        / math.sqrt(2)
        / 0.6744897501960817
    )
    assert [five["rebound_pp"], five["range_mm"]] == pytest.approx(want5, rel=1e-12)
    assert want5 == pytest.approx([0.278, 28.3], abs=0.01)
    fifteen = nz["classes"]["15"]["seed_sd"]
    assert [fifteen["rebound_pp"], fifteen["range_mm"]] == pytest.approx([0.341, 34.1], rel=0.01)
    assert fifteen["rebound_pp"] < 0.5 and fifteen["range_mm"] < 40  # not 2.5 pp, 136 mm
    assert nz["classes"]["15"]["classical_seed_sd"]["rebound_pp"] > 2.5  # the wild pair, reported
    assert nz["classes"]["15"]["runs"] == 8 and nz["classes"]["15"]["dof"] == 4
    # sigma of a residual: the seed sd of a one-run check mean and the measurement sd in quadrature
    g1 = nz["per_group"]["1"]
    assert g1["sigma"]["rebound_pp"] == pytest.approx(math.hypot(fifteen["rebound_pp"], 0.3), rel=1e-12)
    assert g1["sigma"]["range_mm"] == pytest.approx(math.hypot(fifteen["range_mm"], 3.0), rel=1e-12)
    assert g1["runs"] == 2 and g1["class"] == "15" and g1["source"] == "the 15 mm class"


def _draw(rng, k, true, wild=False):
    runs = {g["group"]: rng.normal(size=(k, 2)) * true[g["aggregate_mm"]] + [10.0, 200.0] for g in DESIGN}
    if wild:  # one wild run (a plug let go) in one 15 mm group
        runs[int(rng.choice([1, 2, 3, 4]))][0] += [25.0, 1500.0]
    return runs


def test_pooled_classes_find_the_known_spread():
    """Known spread: 3.0 pp / 60 mm in the 15 mm groups, 0.5 pp / 25 mm in the 5 mm groups, 3 runs a
    group (one check seed and two reference seeds), 400 data sets.  The groups of a class always get
    the same sigma; its median over the data sets is within 6 % of the truth for each class and
    output; with one wild run (+25 pp, +1500 mm) in a 15 mm group it is within 30 % (measured 1.22),
    the classical pooled sd 2.5-7 x off; the 5 mm class is untouched by it (the old one-figure
    estimate gave the 5 mm groups about 11 x their spread)."""
    true = {15.0: np.array([3.0, 60.0]), 5.0: np.array([0.5, 25.0])}
    cls = np.array([g["aggregate_mm"] for g in DESIGN])
    for wild in (False, True):
        rng = np.random.default_rng(0)
        ratio = {15.0: [], 5.0: []}
        classical, old = [], []
        for _ in range(400):
            runs = _draw(rng, 3, true, wild)
            nz = class_noise(DESIGN, runs, check_seeds=1, measurement_sd=(0.0, 0.0))
            sig = np.array(nz["sigma"])
            for c in ratio:
                assert np.ptp(sig[cls == c], axis=0).max() == 0.0
                ratio[c].append(sig[cls == c][0] / true[c])
            k = nz["classes"]["15"]["classical_seed_sd"]
            classical.append(np.array([k["rebound_pp"], k["range_mm"]]) / true[15.0])
            pooled = np.sqrt(np.mean([r.var(axis=0, ddof=1) for r in runs.values()], axis=0))
            old.append(pooled / true[5.0])
        med = {c: np.median(v, axis=0) for c, v in ratio.items()}
        if not wild:
            for c in med:
                assert med[c] == pytest.approx([1.0, 1.0], abs=0.06)
        else:
            assert np.all(med[15.0] < 1.3) and np.all(med[15.0] > 1.0)
            assert med[5.0] == pytest.approx([1.0, 1.0], abs=0.06)
            assert np.all(np.median(classical, axis=0) > 2.5)
            assert np.all(np.median(old, axis=0) > 8)


def test_a_class_without_replicates_takes_every_groups_estimate():
    """One run in each 5 mm group: that class's seed sd is the robust estimate of all groups
    together, said in its source; a group of one run adds nothing to any estimate."""
    rng = np.random.default_rng(1)
    runs = {g["group"]: rng.normal(size=(3 if g["aggregate_mm"] == 15 else 1, 2)) for g in DESIGN}
    nz = class_noise(DESIGN, runs, check_seeds=2, measurement_sd=(0.3, 3.0))
    allg = robust_sd(list(runs.values()))
    assert nz["classes"]["5"]["source"].startswith("all groups")
    assert nz["classes"]["5"]["seed_sd"]["rebound_pp"] == pytest.approx(allg[0], rel=1e-12)
    assert nz["classes"]["15"]["seed_sd"]["rebound_pp"] == pytest.approx(allg[0], rel=1e-12)
    s = nz["per_group"]["5"]["sigma"]["rebound_pp"]
    assert s == pytest.approx(math.hypot(allg[0] / math.sqrt(2), 0.3), rel=1e-12)  # two check seeds


def test_the_structure_test_weighs_each_group_by_its_class_noise(tmp_path):
    """The audit's pairs again, with a residual that is an offset (+1.2 pp on every group, small
    scatter): one pooled sigma (1.83 pp, set by group 4's wild pair) calls it noise (chi-square p
    near 1); each group at its class's sigma (0.41-0.45 pp) finds it, while the F test on the
    factors, which no sigma enters, is the same both ways."""
    from taichi_shotcrete.calibration.noise import fit_noise
    from taichi_shotcrete.calibration.residual import structure

    base, store = _audit_store(tmp_path)
    rng = np.random.default_rng(11)
    rows = [
        {
            "rebound_pct": g["rebound_pct"] - 1.2 + 0.2 * e[0],
            "spray_range_mm": g["spray_range_mm"] + 5.0 * e[1],
        }
        for g, e in zip(DESIGN, rng.normal(size=(len(DESIGN), 2)))
    ]
    rep = {"design": {"check_seeds": 1}, "fitted": FIT, "groups": rows}
    se = replicate_seed_se(DESIGN, base, rep, 1, "cpu", store)
    old = structure(DESIGN, rep, seed_se=se)
    nz = fit_noise(DESIGN, base, FIT, 1, 1, (0.3, 3.0), "cpu", store)
    new = structure(DESIGN, rep, seed_se=se, noise=nz)
    assert old["rebound_pp"]["sigma"] == pytest.approx(math.hypot(1.80, 0.3), abs=0.01)
    assert old["rebound_pp"]["chi2_p"] > 0.5 and not old["rebound_pp"]["beyond_noise"]
    assert new["rebound_pp"]["sigma_per_group"] == pytest.approx([s[0] for s in nz["sigma"]], rel=1e-12)
    assert max(new["rebound_pp"]["sigma_per_group"]) < 0.5
    assert new["rebound_pp"]["chi2_p"] < 1e-6 and new["rebound_pp"]["beyond_noise"]
    assert new["rebound_pp"]["seed_spread_source"] == nz["source"]
    for k in ("rebound_pp", "range_mm"):
        assert new[k]["factor_p"] == pytest.approx(old[k]["factor_p"], rel=1e-12)
    # without two runs of a group the noise is not usable and the pooled figure stays
    nz1 = fit_noise(DESIGN, base, FIT, 1, 0, (0.3, 3.0), "cpu", store)
    assert not nz1["usable"]
    assert structure(DESIGN, rep, seed_se=se, noise=nz1)["rebound_pp"]["chi2"] == old["rebound_pp"]["chi2"]


def test_measurement_sd_from_the_interaction_contrasts():
    """``--measurement-sd interactions``: on the field data the four interaction contrasts of the
    2^3 give 0.60 pp and 9.9 mm (the audit's figures, ``../shared/LOOP-AUDIT.md`` 2.4); on data
    made of main effects plus noise of sd 1 the estimate of sd^2 is unbiased, and main effects
    alone give zero; a design that is not a full two-level factorial is refused by name."""
    from taichi_shotcrete.batch.field import read_groups
    from taichi_shotcrete.calibration.noise import interaction_sd
    from taichi_shotcrete.errors import SettingError

    field = read_groups()
    est = interaction_sd(field)
    assert est["dof"] == 4
    assert est["rebound_pp"]["sd"] == pytest.approx(0.5955, abs=1e-4)
    assert est["range_mm"]["sd"] == pytest.approx(9.868, abs=1e-3)
    lo, hi = est["rebound_pp"]["ci95"]
    assert lo < est["rebound_pp"]["sd"] < hi
    rng = np.random.default_rng(3)
    F = np.array(
        [[g[k] for k in ("aggregate_mm", "spray_distance_m", "contraction_angle_deg")] for g in field]
    )
    main = 2.0 * F[:, 0] - 30.0 * F[:, 1] + 1.5 * F[:, 2]
    assert interaction_sd([g | {"rebound_pct": m} for g, m in zip(field, main)])["rebound_pp"]["sd"] < 1e-9
    s2 = [
        interaction_sd([g | {"rebound_pct": m + e} for g, m, e in zip(field, main, rng.normal(size=8))])[
            "rebound_pp"
        ]["sd"]
        ** 2
        for _ in range(2000)
    ]
    assert np.mean(s2) == pytest.approx(1.0, abs=0.06)  # se of the mean: sqrt(2 / 4 / 2000) = 0.016
    with pytest.raises(SettingError, match="--measurement-sd"):
        interaction_sd(field[:6])
    with pytest.raises(SettingError, match="--measurement-sd"):
        interaction_sd([g | {"spray_distance_m": 0.8} if g["group"] == 1 else g for g in field])
