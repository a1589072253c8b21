"""The one executor of batches: stored results are skipped on restart (a batch killed
with SIGKILL loses only its runs in flight and repeats none), and a Dask LocalCluster on
loopback gives the same results as the local process pool."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from taichi_shotcrete.batch.executor import Job, connect_dask, run_jobs
from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.shotcrete.settings import preset

SCRIPT = textwrap.dedent("""
    import json, os, sys, time
    from taichi_shotcrete.batch.executor import Job, run_jobs

    LOG = sys.argv[1]

    def slow(cfg, seed, arch):
        with open(LOG, "a") as f:
            f.write(f"start {seed}\\n")
        time.sleep(0.4)
        with open(LOG, "a") as f:
            f.write(f"end {seed}\\n")
        return {"rebound_pct": float(seed), "spray_range_mm": 2.0 * seed}

    if __name__ == "__main__":
        with open(LOG, "a") as f:
            f.write("batch\\n")
        jobs = [Job({"x": 1}, s) for s in range(1, 9)]
        res = run_jobs(jobs, sys.argv[2], workers=2, fn=slow, log=lambda m: print(m, flush=True))
        print("RESULT", json.dumps([r["rebound_pct"] for r in res]), flush=True)
""")


def test_killed_batch_restarts_without_losing_or_repeating_runs(tmp_path):
    script = tmp_path / "batch.py"
    script.write_text(SCRIPT)
    log, store = tmp_path / "log.txt", tmp_path / "store"
    p = subprocess.Popen(
        [sys.executable, str(script), str(log), str(store)],
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    t0 = time.time()
    while time.time() - t0 < 60:
        if store.exists() and len(list(store.glob("*.json"))) >= 3:
            break
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    time.sleep(0.6)  # orphaned pool workers finish their sleep and find no parent
    stored_before = {json.loads(f.read_text())["seed"] for f in store.glob("*.json")}
    assert 3 <= len(stored_before) < 8
    out = subprocess.run(
        [sys.executable, str(script), str(log), str(store)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stdout + out.stderr
    line = next(x for x in out.stdout.splitlines() if x.startswith("RESULT"))
    assert json.loads(line[6:]) == [float(s) for s in range(1, 9)]  # none lost, in order
    assert f"{len(stored_before)} of 8 already stored" in out.stdout
    second = log.read_text().split("batch\n")[2]
    started_again = {int(x.split()[1]) for x in second.splitlines() if x.startswith("start")}
    assert started_again == set(range(1, 9)) - stored_before  # none repeated
    assert len(list(store.glob("*.json"))) == 8


def tiny(**kw):
    return preset("quick").with_settings(
        {
            "batch_length_m": 0.01,
            "relax_cycles": 300,
            "settle_s": 0.005,
            "max_time_s": 0.06,
            "spray_distance_m": 0.6,
            "bond_strength_scale": 30.0,
        }
        | kw
    )


def test_dask_local_cluster_equals_local_pool(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    # one job: the worker process compiles the scene, which is most of the cost (two took 4 min)
    jobs = [Job(tiny().as_dict(), 1, tag={"n": 1})]
    local = run_jobs(jobs, tmp_path / "local", workers=1, log=lambda m: None)
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = run_jobs(jobs, tmp_path / "dask", dask=client, log=lambda m: None)
        again = run_jobs(jobs, tmp_path / "dask", dask=cluster.scheduler_address, log=lambda m: None)
    for a, b, c in zip(local, remote, again):
        for k in ("rebound_pct", "spray_range_mm", "steps", "particles", "mass_sprayed_kg"):
            assert a[k] == b[k] == c[k], k
    assert local[0]["steps"] > 0


def test_bad_dask_address():
    pytest.importorskip("dask.distributed")
    with pytest.raises(SettingError, match="--dask"):
        connect_dask("not an address")


def test_model_revision_separates_stored_runs(tmp_path, monkeypatch):
    """A run stored by an older revision of the code is not reused by a newer one."""
    from taichi_shotcrete.shotcrete import store_keys

    calls = []

    def fn(cfg, seed, arch):
        calls.append(seed)
        return {"rebound_pct": float(seed), "spray_range_mm": 1.0, "wall_time_s": 0.0}

    job = Job({"a": 1.0}, 3)
    k1 = job.key
    run_jobs([job], tmp_path, workers=0, fn=fn, log=lambda *a: None)
    run_jobs([job], tmp_path, workers=0, fn=fn, log=lambda *a: None)
    assert calls == [3]  # stored, skipped
    newer = store_keys.MODEL_REVISION + 1
    monkeypatch.setattr(store_keys, "MODEL_REVISION", newer)
    assert job.key != k1
    res = run_jobs([job], tmp_path, workers=0, fn=fn, log=lambda *a: None)
    assert calls == [3, 3] and res[0]["model_revision"] == newer


def test_added_setting_off_keeps_the_key():
    """A setting added later, at its off value, leaves the key of a run as it was."""
    cfg = preset("quick").as_dict()
    old = {k: v for k, v in cfg.items() if k != "itz_bond_scale"}
    assert cfg["itz_bond_scale"] == 1.0
    assert Job(cfg, 1).key == Job(old, 1).key
    assert Job(cfg | {"itz_bond_scale": 0.5}, 1).key != Job(old, 1).key


def test_settings_that_do_nothing_stay_out_of_the_key():
    """The deposit damping's delay and layer change a run's key only while it is damped."""
    cfg = preset("default").as_dict()
    assert cfg["deposit_local_damping"] > 0.0
    for k, v in (("deposit_damping_delay_s", 0.004), ("deposit_layer_m", 0.2)):
        assert Job(cfg | {k: v}, 1).key != Job(cfg, 1).key, k
        off = cfg | {"deposit_local_damping": 0.0}
        assert Job(off | {k: v}, 1).key == Job(off, 1).key, k
    assert Job(off, 1).key != Job(cfg, 1).key


def test_speed_coupling_at_the_reference_angle_is_the_run_without_it():
    """At the reference angle the angle coupling's speed term is inert: the key is the run's
    without it; at any other angle it is a different run."""
    cfg = preset("default").as_dict()
    assert cfg["angle_speed_coeff_per_deg"] == 0.0
    at_ref = cfg | {"contraction_angle_deg": cfg["angle_ref_deg"]}
    off_ref = cfg | {"contraction_angle_deg": cfg["angle_ref_deg"] + 2.0}
    for k in (-0.05, 0.05):
        assert Job(at_ref | {"angle_speed_coeff_per_deg": k}, 1).key == Job(at_ref, 1).key
        assert Job(off_ref | {"angle_speed_coeff_per_deg": k}, 1).key != Job(off_ref, 1).key
    # the divergence acts at every angle, the reference one included
    assert Job(at_ref | {"angle_divergence_coeff": 0.5}, 1).key != Job(at_ref, 1).key
    # and the exit speed it leaves is the same number, not a near one
    from dataclasses import replace

    p = preset("default")
    ref = replace(p, contraction_angle_deg=p.angle_ref_deg)
    for k in (-0.05, 0.05):
        assert replace(ref, angle_speed_coeff_per_deg=k).exit_speed_m_s == ref.exit_speed_m_s
        assert (
            replace(p, contraction_angle_deg=8.0, angle_speed_coeff_per_deg=k).exit_speed_m_s != p.speed_m_s
        )
