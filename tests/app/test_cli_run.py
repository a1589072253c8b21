"""``shotcrete run`` from the command line, as a user runs it: a quick run's files and figures, and
a bad setting refused before any work."""

import json
import subprocess
import sys


def test_cli_run_quick(tmp_path):
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "taichi_shotcrete.cli",
            "run",
            "--quick",
            "--seeds",
            "2",
            "--set",
            "spray_distance_m=0.2",
            "--set",
            "batch_length_m=0.012",
            "--out",
            str(tmp_path),
            "--workers",
            "2",
            "--publish",
            str(tmp_path / "results"),
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    s = json.loads((tmp_path / "summary.json").read_text())
    # --publish: the dated report holds the command, the revision and the run's figures
    (report,) = (tmp_path / "results").glob("20??-??-??-run-quick.md")
    text = report.read_text()
    assert "--set spray_distance_m=0.2" in text and "model revision" in text
    assert f"{s['rebound_pct']:.2f}" in text
    # the jet as it left the outlet: a median speed at most the launch speed's 20 m/s (plus 10 %: a
    # particle pushed from behind may leave faster) and above a tenth of it, stated on stderr
    assert 2.0 < s["exit_speed_p50_m_s"] <= 22.0 and s["exit_speed_p10_m_s"] <= s["exit_speed_p50_m_s"]
    assert 0.0 <= s["exit_divergence_p50_deg"] <= s["exit_divergence_p90_deg"] < 90.0
    assert "the jet at the outlet" in p.stderr
    for k in (
        "rebound_pct",
        "rebound_pct_ci95",
        "spray_range_mm",
        "spray_range_mm_ci95",
        "seeds",
        "particles",
        "mass_sprayed_kg",
        "wall_time_s",
    ):
        assert k in s
    assert s["seeds"] == 2 and 0 <= s["rebound_pct"] <= 100
    assert (tmp_path / "settings.json").exists()
    assert len(list((tmp_path / "runs").glob("seed_*.json"))) == 2
    # a second call finds both runs done and repeats none
    p2 = subprocess.run(
        [
            sys.executable,
            "-m",
            "taichi_shotcrete.cli",
            "run",
            "--quick",
            "--seeds",
            "2",
            "--set",
            "spray_distance_m=0.2",
            "--set",
            "batch_length_m=0.012",
            "--out",
            str(tmp_path),
            "--params",
            "paper",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert "runs done 1/2" in p.stderr  # the executor's progress line
    # --params paper is Table 6 as published, the defaults: the same runs, all found stored
    assert p2.returncode == 0 and "runs done" not in p2.stderr
    s2 = json.loads((tmp_path / "summary.json").read_text())
    assert s2["rebound_pct"] == s["rebound_pct"]
    label = "parameters: Table 6 as published"
    assert label in p.stderr and label in p2.stderr and s2["parameters"].startswith("Table 6 as published")
    assert "--set spray_distance_m=0.2, batch_length_m=0.012" in p.stderr


def test_params_label_names_the_parameter_set():
    from argparse import Namespace

    from taichi_shotcrete.cli.common import params_label, preset_with_params

    assert params_label(Namespace(params=None)) == params_label(Namespace(params="paper"))
    assert params_label(Namespace(params="impact-bonds")).endswith(
        "(taichi_shotcrete/data/impact_bonds.toml)"
    )
    assert params_label(Namespace(params="x/fitted.toml")) == "x/fitted.toml (a parameter file)"
    paper = preset_with_params(Namespace(quick=True, params="paper"))
    assert paper == preset_with_params(Namespace(quick=True, params=None))
    assert preset_with_params(Namespace(quick=True, params="impact-bonds")) != paper


def test_cli_run_bad_setting():
    p = subprocess.run(
        [sys.executable, "-m", "taichi_shotcrete.cli", "run", "--quick", "--set", "spray_distance_m=9"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and "spray_distance_m" in p.stderr
