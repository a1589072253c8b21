"""The paper's sweeps: bad input, the best-setting statistics, and a sweep killed half way
and restarted that completes with no run lost or repeated (real spraying runs, tiny batch)."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from taichi_shotcrete.batch.sweep import _bootstrap_best, _curvature, _paired_trend, run_sweep
from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.shotcrete.settings import preset

TINY = [
    "--set",
    "batch_length_m=0.01",
    "--set",
    "relax_cycles=300",
    "--set",
    "settle_s=0.005",
    "--set",
    "max_time_s=0.06",
    "--set",
    "bond_strength_scale=30",
]


def test_sweep_bad_input(tmp_path):
    with pytest.raises(SettingError, match="STUDY"):
        run_sweep("height", preset("quick"), tmp_path)
    with pytest.raises(SettingError, match="--seeds"):
        run_sweep("angle", preset("quick"), tmp_path, seeds=1)
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "taichi_shotcrete.cli",
            "sweep",
            "angle",
            "--classes",
            "5-99",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and "aggregate_mm" in p.stderr


def test_best_setting_statistics():
    rng = np.random.default_rng(0)
    x = np.array([0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2])
    u = [10 + 40 * (v - 0.9) ** 2 + rng.normal(0, 0.1, 5) for v in x]  # U shape, vertex 0.9
    c = _curvature(x, u, rng)
    assert c["u_shaped"] and c["vertex"] == pytest.approx(0.9, abs=0.03) and c["curvature_ci95"][0] > 0
    lin = [10 + 2 * v + rng.normal(0, 0.1, 5) for v in x]
    assert not _curvature(x, lin, rng)["u_shaped"]
    p = _bootstrap_best(u, rng)
    assert p.sum() == pytest.approx(1.0) and int(np.argmax(p)) == 3
    # paired: each seed's curve rises by 2 %/m plus a packing offset far larger than the
    # rise (common random numbers); seed by seed the slope is exact, pooled the offsets swamp it
    offset = np.array([0.0, 5.0, -4.0])
    paired = [2.0 * v + offset for v in x]
    tr = _paired_trend(x, paired)
    assert tr["slope_per_seed"] == pytest.approx([2.0] * 3) and tr["rising"] and not tr["falling"]
    assert tr["curvature"] == pytest.approx(0.0, abs=1e-9)
    assert not _curvature(x, paired, rng)["u_shaped"]


@pytest.mark.slow  # 1.5 min; the executor's own kill-and-restart test runs by default
def test_sweep_killed_and_restarted(tmp_path):
    cmd = [
        sys.executable,
        "-m",
        "taichi_shotcrete.cli",
        "sweep",
        "angle",
        "--quick",
        "--classes",
        "5-11",
        "--values",
        "5,7",
        "--seeds",
        "2",
        "--workers",
        "1",
        "--out",
        str(tmp_path),
    ] + TINY
    p = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    store = tmp_path / "runs"
    t0 = time.time()
    while time.time() - t0 < 600 and not (store.exists() and list(store.glob("*.json"))):
        time.sleep(0.2)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    before = {f.name for f in store.glob("*.json")}
    assert 1 <= len(before) < 4
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"{len(before)} of 4 already stored" in out.stderr
    ran_again = [ln for ln in out.stderr.splitlines() if "sweep angle done" in ln]
    assert len(ran_again) == 4 - len(before)  # none repeated
    after = {f.name for f in store.glob("*.json")}
    assert before <= after and len(after) == 4  # none lost
    summ = json.loads((tmp_path / "sweep_angle.json").read_text())
    assert [r["contraction_angle_deg"] for r in summ["rows"]] == [5.0, 7.0]
    assert all(r["seeds"] == 2 for r in summ["rows"])
    assert summ["best"]["5-11"]["best"] in (5.0, 7.0)
    assert (tmp_path / "sweep_angle.png").stat().st_size > 10_000


def test_sweep_reads_a_shared_store(tmp_path):
    """``store=``: a sweep whose runs are all stored there runs none and tabulates those
    (the runs here are written by hand, with the keys the sweep's own jobs have)."""
    from taichi_shotcrete.batch.executor import Job
    from taichi_shotcrete.batch.sweep import STUDIES

    base, spec, store = preset("quick"), STUDIES["angle"], tmp_path / "shared"
    store.mkdir()
    rebound = {(5.0, 1): 4.0, (5.0, 2): 6.0, (7.0, 1): 1.0, (7.0, 2): 2.0}
    for (v, s), rb in rebound.items():
        cfg = base.with_settings({"aggregate_mm": "5-11", spec["setting"]: v} | spec["fixed"])
        key = Job(cfg.as_dict(), s, "cpu").key
        (store / f"{key}.json").write_text(
            json.dumps({"rebound_pct": rb, "spray_range_mm": 100.0 + v, "particles": 10, "key": key})
        )
    lines = []
    summ = run_sweep(
        "angle",
        base,
        tmp_path / "out",
        seeds=2,
        classes=["5-11"],
        values=[5.0, 7.0],
        workers=1,
        log=lines.append,
        store=store,
    )
    assert not any("to run" in ln for ln in lines), lines  # every run came from the store
    assert not (tmp_path / "out" / "runs").exists()
    assert [r["rebound_pct"] for r in summ["rows"]] == [5.0, 1.5]
    assert summ["best"]["5-11"]["best"] == 7.0
    md = (tmp_path / "out" / "sweep_angle.md").read_text().splitlines()
    assert md[0].startswith("# Table 8") and "2 seeds" in md[0]
    # mean +- 95 % CI half-width of seeds (1, 2) at 7 deg: 1.5 +- t(0.975, 1) x sd / sqrt(2) = 12.71 x 0.5 =
    # 6.35
    assert "| 5-11 | 7 | 1.50 ± 6.35 | 107 ± 0 | 2 |" in md
    # 5 and 7 deg are not distinguishable with 2 seeds: agreeing with the paper says nothing
    assert not summ["best"]["5-11"]["decided"]
    assert any(ln.startswith("| 5-11 | 7 deg |") and "| 7/8 | undecided" in ln for ln in md)
    # the paired slope, seed by seed: (1 - 4) / 2 and (2 - 6) / 2 %/deg
    assert summ["best"]["5-11"]["paired_trend"]["slope_per_seed"] == pytest.approx([-1.5, -2.0])
