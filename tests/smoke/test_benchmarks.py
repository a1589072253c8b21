"""The benchmarks run for a few steps; the pack benchmark reproduces the peers'
end state (kinetic energy) code to code."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from taichi_shotcrete.errors import SettingError

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


sys.path.insert(0, os.path.join(ROOT, "benchmarks"))


def test_pack_smoke(capsys, tmp_path):
    import pack

    dump = tmp_path / "final.txt"
    out = pack.main(["--n", "5", "--steps", "20", "--threads", "1", "--json", "--dump", str(dump)])
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in (
        "n_particles",
        "steps",
        "seconds",
        "particle_steps_per_s",
        "contacts_per_particle",
        "peak_rss_mb",
    ):
        assert key in printed
    assert printed["n_particles"] == 125 and out["removed"] == 0
    table = np.loadtxt(dump)
    assert table.shape == (125, 6)


def test_pack_over_two_ranks_equals_one_process(capsys, tmp_path):
    import pack

    one, two = tmp_path / "one.txt", tmp_path / "two.txt"
    a = pack.main(
        ["--n", "6", "--steps", "150", "--threads", "1", "--serial", "on", "--json", "--dump", str(one)]
    )
    b = pack.main(["--n", "6", "--steps", "150", "--ranks", "2", "--json", "--dump", str(two)])
    capsys.readouterr()
    assert b["ranks"] == 2 and b["n_particles"] == 216
    assert b["contacts_per_particle"] == a["contacts_per_particle"]
    assert b["kinetic_energy_j"] == pytest.approx(a["kinetic_energy_j"], rel=1e-12)
    np.testing.assert_array_equal(np.loadtxt(one), np.loadtxt(two))
    with pytest.raises(SystemExit):
        pack.main(["--n", "6", "--ranks", "0"])


def test_jet_smoke(capsys):
    import jet

    out = jet.main(["--n", "300", "--steps", "20", "--threads", "1", "--json"])
    assert out["n_particles"] == 300
    assert out["removed"] == 0


def test_jet_initial_state_is_the_specified_rsa():
    """The first spheres of our RSA placement are deterministic and non-overlapping."""
    import jet

    x = jet.rsa_cylinder(400)
    d = np.linalg.norm(x[:, None] - x[None], axis=-1) + np.eye(len(x))
    assert d.min() >= 2 * 2.5e-3
    assert (np.hypot(x[:, 1], x[:, 2]) <= jet.RCYL - 2.5e-3 + 1e-12).all()
    np.testing.assert_array_equal(x, jet.rsa_cylinder(400))


PEERS_INIT = os.path.join(ROOT, "..", "shared", "bench", "peers", "gen_init.py")


@pytest.mark.skipif(not os.path.exists(PEERS_INIT), reason="the peers' scripts are not beside this checkout")
def test_jet_rsa_equals_peers_generator(tmp_path):
    """Our RSA gives exactly the peers' initial jet state (first 400 spheres)."""
    import jet

    code = (
        f"import sys; sys.path.insert(0, {os.path.dirname(PEERS_INIT)!r}); import common as C; C.JET_N = "
        "400; "
        "import gen_init as G; import numpy as np; p, _ = G.jet_positions(); "
        f"np.save({str(tmp_path / 'p.npy')!r}, p)"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    np.testing.assert_array_equal(np.load(tmp_path / "p.npy"), jet.rsa_cylinder(400))


def test_pack20_kinetic_energy_matches_peers():
    """pack n=20 after 50 + 5000 steps: the three peer codes agree on KE = 5.2418e-7 J to ~1e-5."""
    import pack

    out = pack.main(["--n", "20", "--threads", "1"])
    assert out["kinetic_energy_j"] == pytest.approx(5.2418e-7, rel=1e-4)


@pytest.mark.slow  # two real scenes (~1.5 min); the pack and jet smokes stay in the default run
def test_spray_benchmark_smoke(capsys, tmp_path):
    """The real scene, two tiny runs at a fixed simulated time: the rates are made of the runs'
    own counts, the phases add up to the stepping time, the cost of an answer follows from the
    seed spread; a bad option is named before any run."""
    import spray

    tiny = ["--set", "spray_distance_m=0.2", "--set", "batch_length_m=0.008", "--set", "relax_cycles=200"]
    out = spray.main(
        ["--seeds", "2", "--sim-time-s", "0.03", "--json", "--out", str(tmp_path / "s.json"), *tiny]
    )
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed["particle_steps_per_s"] == pytest.approx(out["particle_steps_per_s"])
    assert json.loads((tmp_path / "s.json").read_text())["steps"] == out["steps"]
    second = out["runs"][1]
    dt = second["sim_time_s"] / second["steps"]
    assert 0.03 <= second["sim_time_s"] <= 0.03 + 260 * dt  # the cap at a chunk's end: no stop rule
    phase_s = sum(p["seconds"] for p in second["phases"].values())
    assert phase_s == pytest.approx(second["step_s"], rel=1e-9)
    relax = second["phases"]["compile"]["steps"] + second["phases"]["relax"]["steps"]
    assert relax == 200 and second["phases"]["flight"]["steps"] > 0
    assert out["particle_steps_per_s"] > 0 and 0 < out["host_share"] < 1 and out["neighbour_builds"] > 0
    sd = float(np.std(out["rebound_pct"], ddof=1))
    assert out["seed_sd_pp"] == pytest.approx(sd)
    if sd > 0:
        from scipy.stats import t

        need = math.ceil((t.ppf(0.975, 1) * sd / 0.5) ** 2)
        assert out["seeds_for_ci95_0p5"] == need
        assert out["core_s_for_ci95_0p5"] == pytest.approx(need * out["run_wall_s"])
    assert out["params"] is None
    with pytest.raises(SettingError, match="--sim-time-s"):
        spray.main(["--sim-time-s", "9"])
    with pytest.raises(SettingError, match="--params"):
        spray.main(["--params", str(tmp_path / "none.toml")])
