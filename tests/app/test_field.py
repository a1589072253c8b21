"""The field groups: the data file read and validated, and the quick field test from the command line."""

import csv
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from taichi_shotcrete.errors import SettingError


def test_field_groups_read_and_validated(tmp_path):
    from taichi_shotcrete.batch.field import read_groups

    g = read_groups()
    assert [r["group"] for r in g] == list(range(1, 9))
    bad = tmp_path / "bad.csv"
    bad.write_text(
        "group,aggregate_mm,spray_distance_m,contraction_angle_deg,spray_range_mm,rebound_pct\n"
        "1,15,0.6,six,225,12.5\n"
    )
    with pytest.raises(SettingError, match="line 2 column contraction_angle_deg"):
        read_groups(bad)
    bad.write_text(
        "group,aggregate_mm,spray_distance_m,contraction_angle_deg,spray_range_mm\n1,15,0.6,6,225\n"
    )
    with pytest.raises(SettingError, match="column rebound_pct"):
        read_groups(bad)


def test_quick_field_test_cli(tmp_path):
    """The quick field test on two of the field's groups (one of each aggregate class) x 2 seeds,
    with a smaller batch (the 8 groups' reading is tested above)."""
    import csv

    from taichi_shotcrete.batch.field import COLUMNS

    data = tmp_path / "two.csv"
    data.write_text(
        "group,aggregate_mm,spray_distance_m,contraction_angle_deg,spray_range_mm,rebound_pct\n"
        "1,15,0.6,6,225,12.52\n8,5,1.0,8,223,10.56\n"
    )
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "taichi_shotcrete.cli",
            "field-test",
            "--quick",
            "--seeds",
            "2",
            "--data",
            str(data),
            "--set",
            "batch_length_m=0.01",
            "--set",
            "relax_cycles=300",
            "--set",
            "settle_s=0.005",
            "--workers",
            "1",  # one process compiles the scene once (two workers compile it twice)
            "--out",
            str(tmp_path / "ft"),
        ],
        capture_output=True,
        text=True,
        timeout=1200,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    with open(tmp_path / "ft" / "field_test.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0].keys()) == COLUMNS and [r["group"] for r in rows] == ["1", "8"]
    # the issue's columns come first, in its order (a contract with users' scripts)
    assert COLUMNS[:12] == [
        "group",
        "aggregate_mm",
        "spray_distance_m",
        "contraction_angle_deg",
        "rebound_pct",
        "rebound_pct_ci95",
        "spray_range_mm",
        "spray_range_mm_ci95",
        "measured_rebound_pct",
        "measured_spray_range_mm",
        "paper_rebound_pct",
        "paper_spray_range_mm",
    ]
    for r in rows:
        sd = float(r["rebound_pct_sd"])
        # 2 seeds: the 95 % half-width is t(0.975, 1) sd / sqrt(2) = 12.706 sd / sqrt(2)
        assert float(r["rebound_pct_ci95"]) == pytest.approx(12.706 * sd / 2**0.5, rel=2e-3, abs=1e-3)
        # (sd is written to 4 digits, so the ceiling may differ by one)
        assert abs(int(r["seeds_for_ci95_0p5pp"]) - math.ceil((1.96 * sd / 0.5) ** 2)) <= 1
        assert float(r["wall_time_s"]) > 0
        assert r["seeds_fell_off"] == "0"  # batch spraying has no curve to lose a deposit from
        assert 0 <= float(r["rebound_pct"]) <= 100
        assert float(r["measured_rebound_pct"]) > 0 and float(r["paper_rebound_pct"]) > 0
    assert (tmp_path / "ft" / "field_test.png").stat().st_size > 10_000


def test_field_test_adds_seeds_where_the_spread_needs_them(tmp_path):
    """``field-test --target-ci95 0.5``: seeds are added in rounds to each group whose rebound's
    95 % half-width is above 0.5 pp, at most doubling a round, until it meets it or has
    ``--max-seeds``; with a stand-in whose 15 mm groups scatter by 2 pp and 5 mm groups by 0.3 pp,
    every group ends at or below 0.5 pp and the 15 mm groups run several times the seeds."""
    from taichi_shotcrete.batch.field import run_field_test
    from taichi_shotcrete.errors import SettingError
    from taichi_shotcrete.shotcrete.settings import preset

    def stand_in(cfg, seed, arch):
        a = cfg["aggregate_diameter_range_mm"][-1]
        sd = 2.0 if a > 10 else 0.3
        e = np.random.default_rng([int(seed), int(10 * a), int(100 * cfg["spray_distance_m"])]).normal()
        return {"rebound_pct": 12.0 + sd * e, "spray_range_mm": 220.0, "particles": 1, "wall_time_s": 1.0}

    logs = []
    rows = run_field_test(
        preset("quick"),
        2,
        tmp_path,
        workers=0,
        log=logs.append,
        fn=stand_in,
        target_ci95_pp=0.5,
        max_seeds=200,
    )
    seeds = {r["group"]: r["seeds"] for r in rows}
    assert all(r["rebound_pct_ci95"] <= 0.5 for r in rows), rows
    big = [seeds[r["group"]] for r in rows if r["aggregate_mm"] == 15]
    small = [seeds[r["group"]] for r in rows if r["aggregate_mm"] == 5]
    assert min(big) > 3 * max(small), seeds
    steps = [(int(k), int(n)) for line in logs for k, n in re.findall(r"\((\d+) -> (\d+) seeds", line)]
    assert len(steps) >= 8 and all(k < n <= 2 * k for k, n in steps)  # every round at most doubles
    with open(tmp_path / "field_test.csv") as f:
        assert [int(r["seeds"]) for r in csv.DictReader(f)] == [seeds[r["group"]] for r in rows]
    with pytest.raises(SettingError, match="--target-ci95"):
        run_field_test(preset("quick"), 2, tmp_path / "x", workers=0, fn=stand_in, target_ci95_pp=0.0)
    with pytest.raises(SettingError, match="--max-seeds"):
        run_field_test(
            preset("quick"), 2, tmp_path / "x", workers=0, fn=stand_in, target_ci95_pp=0.5, max_seeds=1
        )
