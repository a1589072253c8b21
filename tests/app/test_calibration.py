"""Calibration machinery: data validation, the baselines' MAE, and recovery of known
parameters from data made by a closed-form stand-in for the simulator."""

import json
import math

import numpy as np
import pytest

from taichi_shotcrete.batch.field import read_groups
from taichi_shotcrete.calibration.baselines import paper_mae, regression_mae
from taichi_shotcrete.calibration.calibrate import calibrate
from taichi_shotcrete.calibration.surrogate import Param, Surrogate, parse_param
from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.shotcrete.settings import preset

HEADER = "group,aggregate_mm,spray_distance_m,contraction_angle_deg,spray_range_mm,rebound_pct\n"


def _csv(tmp_path, body, header=HEADER):
    p = tmp_path / "data.csv"
    p.write_text(header + body)
    return p


def test_data_validation_names_line_and_column(tmp_path):
    with pytest.raises(SettingError, match="column rebound_pct"):
        read_groups(_csv(tmp_path, "1,15,0.6,6,225\n", header=HEADER.replace(",rebound_pct", "")))
    with pytest.raises(SettingError, match=r"line 3 column spray_distance_m.*a number"):
        read_groups(_csv(tmp_path, "1,15,0.6,6,225,12\n2,15,far,6,225,12\n"))
    with pytest.raises(SettingError, match=r"line 2 column rebound_pct.*0 \.\. 100"):
        read_groups(_csv(tmp_path, "1,15,0.6,6,225,120\n"))
    with pytest.raises(SettingError, match=r"line 2 column aggregate_mm.*a value"):
        read_groups(_csv(tmp_path, "1,,0.6,6,225,12\n"))
    with pytest.raises(SettingError, match="group number not used before"):
        read_groups(_csv(tmp_path, "1,15,0.6,6,225,12\n1,5,0.6,6,225,12\n"))
    rows = read_groups(_csv(tmp_path, "1,15,0.6,6,225,12\n"))
    assert rows == [
        {
            "group": 1,
            "aggregate_mm": 15.0,
            "spray_distance_m": 0.6,
            "contraction_angle_deg": 6.0,
            "spray_range_mm": 225.0,
            "rebound_pct": 12.0,
        }
    ]


def test_baselines_on_the_field_data():
    """The bars the issue quotes, recomputed from Table 3 and Table 5.

    Table 3 is a 2^3 full factorial, so the 4-parameter regression's hat matrix has h_ii = 4/8
    on every group and each leave-one-out residual is exactly twice the in-sample one
    (e_loo = e / (1 - h_ii)): the leave-one-out MAE is twice the in-sample MAE.  The quoted
    0.80 pp is 0.795 rounded (a tolerance of 0.005 around 0.80 sat on that rounding boundary
    and failed on machines whose sum came out 0.79499999...)."""
    g = read_groups()
    rg = regression_mae(g)
    X = np.array([[1.0, q["aggregate_mm"], q["spray_distance_m"], q["contraction_angle_deg"]] for q in g])
    h = np.diag(X @ np.linalg.solve(X.T @ X, X.T))
    np.testing.assert_allclose(h, 0.5, rtol=1e-12)
    for name in ("rebound_pp", "range_mm"):
        assert rg[f"loo_{name}"] == pytest.approx(2.0 * rg[f"in_sample_{name}"], rel=1e-9)
    assert rg["loo_rebound_pp"] == pytest.approx(0.795, abs=1e-9)
    assert rg["loo_range_mm"] == pytest.approx(11.5, abs=1e-9)
    pm = paper_mae(g)
    assert pm["in_sample_rebound_pp"] == pytest.approx(0.32, abs=0.005)
    assert pm["in_sample_range_mm"] == pytest.approx(11.9, abs=0.05)


def test_param_parsing_errors():
    assert parse_param("bond_strength_scale=3:1000") == Param("bond_strength_scale", 3.0, 1000.0, True)
    assert parse_param("friction_scale=0.5:2:lin").log is False
    for bad in (
        "bond_strength_scale",
        "bond_strength_scale=3",
        "bond_strength_scale=9:3",
        "nosuch=1:2",
        "bond_strength_scale=0:10:log",
        "aggregate_mm=5:10",
    ):
        with pytest.raises(SettingError):
            parse_param(bad)


def test_surrogate_reproduces_a_smooth_function():
    rng = np.random.default_rng(1)
    u = rng.random((16, 2))
    f = lambda u: 10 + 5 * np.sin(2 * u[:, 0]) + 3 * u[:, 1] ** 2
    s = Surrogate(u, f(u))
    q = rng.random((50, 2)) * 0.8 + 0.1
    assert np.abs(s(q) - f(q)).max() < 0.35  # 4 % of the range of f from 16 random points


def test_surrogate_clips_its_extrapolation_to_the_outputs_range():
    # a steep fall towards 0 %: the linear tail of the spline goes below zero beyond the points
    u = np.array([[0.0, 0.0], [0.3, 0.0], [0.0, 0.3], [0.3, 0.3]])
    y = 20.0 - 60.0 * u[:, 0]
    free, bounded = Surrogate(u, y), Surrogate(u, y, (0.0, 100.0))
    far = np.array([[1.0, 0.5]])
    assert free(far)[0] < -10.0  # what the spline says: -40 %
    assert bounded(far)[0] == 0.0
    inside = np.array([[0.15, 0.15]])
    assert bounded(inside)[0] == pytest.approx(free(inside)[0])  # inside the range: untouched


# a closed-form stand-in for the spraying run: rebound falls with bond strength and rises
# with distance; the range grows with friction and size; seeds add +-0.2 pp / 2 mm noise
def fake_run(cfg, seed, arch):
    b = math.log(cfg["bond_strength_scale"])
    fr = cfg["friction_scale"]
    a = cfg["aggregate_diameter_range_mm"][0]
    d = cfg["spray_distance_m"]
    noise = np.random.default_rng(int(seed) + int(1000 * d) + int(a)).normal(size=2)
    rb = 60.0 * math.exp(-0.6 * b) + 4.0 * d + 0.2 * a + 0.2 * noise[0]
    sr = 150.0 + 40.0 * fr + 3.0 * a - 20.0 * d + 2.0 * noise[1]
    return {"rebound_pct": rb, "spray_range_mm": sr, "particles": 100, "wall_time_s": 0.0}


def stand_in_groups(truth: dict) -> list[dict]:
    """Five groups "measured" by the stand-in at ``truth`` (the mean of seeds 101-103)."""
    base = preset("quick")
    rows = []
    for k, (a, d, ang) in enumerate([(15, 0.6, 6), (15, 1.0, 8), (5, 0.6, 6), (5, 1.0, 8), (10, 0.8, 7)], 1):
        cfg = base.with_settings(
            {"aggregate_mm": str(a), "spray_distance_m": d, "contraction_angle_deg": ang} | truth
        ).as_dict()
        r = [fake_run(cfg, s, "cpu") for s in (101, 102, 103)]
        rows.append(
            {
                "group": k,
                "aggregate_mm": float(a),
                "spray_distance_m": d,
                "contraction_angle_deg": float(ang),
                "rebound_pct": float(np.mean([x["rebound_pct"] for x in r])),
                "spray_range_mm": float(np.mean([x["spray_range_mm"] for x in r])),
            }
        )
    return rows


def test_calibration_recovers_known_parameters(tmp_path):
    truth = {"bond_strength_scale": 20.0, "friction_scale": 1.5}
    rows = stand_in_groups(truth)
    base = preset("quick")
    rep = calibrate(
        rows, base, tmp_path, points=16, seeds=2, check_seeds=3, workers=0, log=lambda m: None, fn=fake_run
    )
    assert rep["fitted"]["bond_strength_scale"] == pytest.approx(20.0, rel=0.15)
    assert rep["fitted"]["friction_scale"] == pytest.approx(1.5, rel=0.1)
    assert rep["in_sample_mae_rebound_pp"] < 0.4
    assert rep["in_sample_mae_range_mm"] < 4.0
    assert rep["loo_mae_rebound_pp"] < 0.6
    assert rep["loo_mae_range_mm"] < 6.0
    assert rep["paper"] is None  # these are not the paper's groups
    on_disk = json.loads((tmp_path / "report.json").read_text())
    for key in (
        "in_sample_mae_rebound_pp",
        "in_sample_mae_range_mm",
        "loo_mae_rebound_pp",
        "loo_mae_range_mm",
        "groups",
    ):
        assert key in on_disk
    assert len(on_disk["groups"]) == len(rows)
    assert (tmp_path / "fitted.toml").read_text().count("=") == 2
    assert (tmp_path / "calibration.png").stat().st_size > 10_000
    # a second call finds every run stored and does none again
    calls = []

    def counting(cfg, seed, arch):
        calls.append(seed)
        return fake_run(cfg, seed, arch)

    rep2 = calibrate(
        rows, base, tmp_path, points=16, seeds=2, check_seeds=3, workers=0, log=lambda m: None, fn=counting
    )
    assert calls == []
    assert rep2["fitted"] == rep["fitted"]


@pytest.mark.slow
def test_quick_calibration_cli_with_real_runs(tmp_path):
    """``shotcrete calibrate --quick`` end to end on two groups with a tiny batch (real
    spraying runs through the local pool; 60-120 s, so slow: the
    stand-in calibrations above test calibrate() without the scene, this the command end to end)."""
    import subprocess
    import sys

    data = tmp_path / "two.csv"
    data.write_text(HEADER + "1,15,0.6,6,225,12.52\n2,15,0.6,8,231,11.41\n")
    tiny = [
        "--set",
        "batch_length_m=0.01",
        "--set",
        "relax_cycles=300",
        "--set",
        "settle_s=0.005",
        "--set",
        "max_time_s=0.06",
    ]
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "taichi_shotcrete.cli",
            "calibrate",
            "--quick",
            "--data",
            str(data),
            "--out",
            str(tmp_path / "cal"),
            "--param",
            "bond_strength_scale=10:60",
            "--points",
            "3",
            "--check-seeds",
            "2",
            "--store",
            str(tmp_path / "shared"),
        ]
        + tiny,
        capture_output=True,
        text=True,
        timeout=1200,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    rep = json.loads((tmp_path / "cal" / "report.json").read_text())
    for key in (
        "in_sample_mae_rebound_pp",
        "in_sample_mae_range_mm",
        "loo_mae_rebound_pp",
        "loo_mae_range_mm",
    ):
        assert np.isfinite(rep[key]) and rep[key] >= 0
    assert 10 <= rep["fitted"]["bond_strength_scale"] <= 60
    assert rep["runs"] == 3 * 2 + 2 * 2
    # the runs went to --store, not to OUT/runs
    assert (
        len(list((tmp_path / "shared").glob("*.json"))) == rep["runs"]
        and not (tmp_path / "cal" / "runs").exists()
    )
    assert len(rep["groups"]) == 2 and all(np.isfinite(g["rebound_pct_ci95"]) for g in rep["groups"])
    assert "leave-one-group-out" in p.stdout


def test_packaged_calibration_is_read_by_params():
    from taichi_shotcrete.cli import build_parser
    from taichi_shotcrete.cli.common import base_config as _base_config

    args = build_parser().parse_args(
        ["run", "--quick", "--params", "calibrated-quick", "--set", "friction_scale=1.1"]
    )
    cfg = _base_config(args)
    assert cfg.bond_strength_scale == pytest.approx(18.3508, rel=1e-4)
    assert cfg.friction_scale == 1.1  # --set comes after --params
    assert cfg.deposit_local_damping == 0.0  # the settings it was fitted under
    args = build_parser().parse_args(["run", "--params", "/no/such.toml"])
    with pytest.raises(SettingError, match="--params"):
        _base_config(args)


def _four_groups():
    """Four made-up "measured" groups at the corners of the field design."""
    design = [(15, 0.6, 6), (15, 1.0, 8), (5, 0.6, 6), (5, 1.0, 8)]
    return [
        {
            "group": k,
            "aggregate_mm": float(a),
            "spray_distance_m": d,
            "contraction_angle_deg": float(ang),
            "rebound_pct": 5.0 + k,
            "spray_range_mm": 200.0 + 10 * k,
        }
        for k, (a, d, ang) in enumerate(design, start=1)
    ]


def test_fit_only_writes_the_fit_before_any_check_run(tmp_path):
    """``fit_only``: the design runs, the fit and its leave-one-group-out figures in fit.json
    and fitted.toml, no check run; the full calibration afterwards reuses the design runs
    and ends at the same fit."""
    base = preset("quick")
    rows = _four_groups()
    phases = []

    def counting(cfg, seed, arch):
        phases.append(seed)
        return fake_run(cfg, seed, arch)

    fit = calibrate(
        rows,
        base,
        tmp_path,
        points=6,
        seeds=1,
        check_seeds=2,
        workers=0,
        log=lambda m: None,
        fn=counting,
        fit_only=True,
    )
    assert len(phases) == 6 * 4  # the design only
    assert not (tmp_path / "report.json").exists()
    on_disk = json.loads((tmp_path / "fit.json").read_text())
    assert on_disk["fitted"] == pytest.approx(fit["fitted"])
    assert (tmp_path / "fitted.toml").read_text().count("=") == 2
    loo = np.mean([abs(r["loo_rebound_pct"] - r["measured_rebound_pct"]) for r in on_disk["groups"]])
    assert on_disk["loo_mae_rebound_pp"] == pytest.approx(loo)
    phases.clear()
    rep = calibrate(
        rows, base, tmp_path, points=6, seeds=1, check_seeds=2, workers=0, log=lambda m: None, fn=counting
    )
    assert len(phases) == 2 * 4  # only the check runs
    assert rep["fitted"] == pytest.approx(fit["fitted"])
    assert rep["loo_mae_rebound_pp"] == pytest.approx(fit["loo_mae_rebound_pp"])


def test_given_trials_join_the_design_and_are_checked(tmp_path):
    """Given trials are design points used as given (after the Sobol points); one outside a
    parameter's bounds, or missing a parameter, is refused before any run."""
    base = preset("quick")
    rows = _four_groups()
    calls = []

    def counting(cfg, seed, arch):
        calls.append((cfg["bond_strength_scale"], cfg["friction_scale"]))
        return fake_run(cfg, seed, arch)

    given = [
        {"bond_strength_scale": 7.25, "friction_scale": 0.5},
        {"bond_strength_scale": 300.0, "friction_scale": 2.0},
    ]
    fit = calibrate(
        rows,
        base,
        tmp_path,
        points=2,
        seeds=1,
        check_seeds=1,
        workers=0,
        log=lambda m: None,
        fn=counting,
        fit_only=True,
        given_trials=given,
    )
    assert fit["design"]["points"] == 4 and len(calls) == 4 * 4
    assert calls[-8:] == [(7.25, 0.5)] * 4 + [(300.0, 2.0)] * 4  # exactly as given
    for bad in ({"bond_strength_scale": 2000.0, "friction_scale": 1.0}, {"bond_strength_scale": 10.0}):
        with pytest.raises(SettingError, match="given_trials"):
            calibrate(
                rows,
                base,
                tmp_path / "x",
                points=4,
                workers=0,
                log=lambda m: None,
                fn=counting,
                given_trials=[bad],
            )
    with pytest.raises(SettingError, match="--points"):
        calibrate(
            rows,
            base,
            tmp_path / "y",
            points=1,
            workers=0,
            log=lambda m: None,
            fn=counting,
            given_trials=given[:1],
        )


def test_refine_rounds_add_each_fit_to_the_design_and_reuse_its_check_runs(tmp_path):
    """``refine``: each round's fit joins the design as a given trial whose runs are that
    round's check runs (found in the store, none made twice); the history keeps every
    round; --refine with fewer check seeds than design seeds is refused before any run."""
    base = preset("quick")
    rows = _four_groups()
    calls = []

    def counting(cfg, seed, arch):
        calls.append(
            (
                cfg["bond_strength_scale"],
                cfg["friction_scale"],
                cfg["spray_distance_m"],
                cfg["aggregate_diameter_range_mm"][0],
                seed,
            )
        )
        return fake_run(cfg, seed, arch)

    rep = calibrate(
        rows,
        base,
        tmp_path,
        points=4,
        seeds=1,
        check_seeds=1,
        workers=0,
        log=lambda m: None,
        fn=counting,
        refine=2,
    )
    hist = rep["refine_history"]
    assert [h["round"] for h in hist] == [0, 1, 2]
    assert len(calls) == len(set(calls)) == 4 * 4 + 3 * 4  # the design, then one check per round
    trials = rep["design"]["trial_settings"]
    assert rep["design"]["points"] == 4 + 2 and rep["design"]["given_trials"] == 2
    for k in (0, 1):
        assert trials[4 + k] == pytest.approx(hist[k]["fitted"])
    assert rep["fitted"] == pytest.approx(hist[2]["fitted"])
    on_disk = json.loads((tmp_path / "report.json").read_text())
    assert len(on_disk["refine_history"]) == 3
    # the measured objective at the fit falls as the design fills in near it
    assert hist[2]["check_objective"] < 0.95 * hist[0]["check_objective"]  # 48.7 -> 43.2
    calls.clear()
    with pytest.raises(SettingError, match="--refine"):
        calibrate(
            rows,
            base,
            tmp_path / "x",
            points=4,
            seeds=2,
            check_seeds=1,
            workers=0,
            log=lambda m: None,
            fn=counting,
            refine=1,
        )
    assert calls == []


def test_calibration_with_the_gp_emulator_recovers_known_parameters(tmp_path):
    """``emulator="gp"`` (``calibrate --emulator gp``): the Gaussian process with the measured seed
    noise (2 seeds a point) in place of the spline recovers the stand-in's parameters as well, and
    the report names it; a misspelt emulator is refused before any run."""
    rows = stand_in_groups({"bond_strength_scale": 20.0, "friction_scale": 1.5})
    base = preset("quick")
    kw = dict(points=16, seeds=2, check_seeds=3, workers=0, log=lambda m: None, fn=fake_run)
    rep = calibrate(rows, base, tmp_path, emulator="gp", **kw)
    assert rep["fitted"]["bond_strength_scale"] == pytest.approx(20.0, rel=0.15)
    assert rep["fitted"]["friction_scale"] == pytest.approx(1.5, rel=0.1)
    assert rep["in_sample_mae_rebound_pp"] < 0.4 and rep["in_sample_mae_range_mm"] < 4.0
    assert rep["design"]["emulator"] == "gp" and "measured seed variance" in rep["design"]["surrogate"]
    assert all(np.isfinite(v) for v in rep["design"]["surrogate_cv_rmse"].values())
    # a refine round adds the fit and the emulator's optimistic point (uncertain and promising)
    ref = calibrate(rows, base, tmp_path / "r", emulator="gp", refine=1, **(kw | {"points": 8}))
    h = ref["refine_history"]
    assert len(h) == 2 and h[1]["trials"] == h[0]["trials"] + 2 and "explored" in h[0]
    assert ref["design"]["given_trials"] == 2
    assert ref["fitted"]["bond_strength_scale"] == pytest.approx(20.0, rel=0.2)
    with pytest.raises(SettingError, match="--emulator"):
        calibrate(rows, base, tmp_path / "x", emulator="kriging", **kw)
    assert not (tmp_path / "x" / "runs").exists()
