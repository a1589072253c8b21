"""The single-impact bed experiment: Wilson's interval, a stone on the bare wall (no
aggregate-wall bond, restitution 0.37: it always rebounds), the files; a bed that is a bed
(slow: ``pytest -m slow``)."""

import csv
import math

import pytest

from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.shotcrete import preset
from taichi_shotcrete.shotcrete.contacts import scene_contact_table
from taichi_shotcrete.shotcrete.impact import bed_config, run_impacts, wilson


def test_wilson_interval():
    lo, hi = wilson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(3.8416 / 23.8416, rel=1e-9)  # z^2 / (n + z^2) at k = 0
    lo, hi = wilson(10, 20)
    assert lo < 0.5 < hi and hi - 0.5 == pytest.approx(0.5 - lo, rel=1e-12)
    for k in range(0, 21, 5):
        lo, hi = wilson(k, 20)
        assert 0 <= lo <= k / 20 <= hi <= 1


def test_impacts_on_the_bare_wall(tmp_path):
    cfg = preset("quick").with_settings({"relax_cycles": "200"})
    (bare,) = run_impacts(cfg, [5.0], [20.0], [0.0], 3, tmp_path, log=lambda *a: None)
    assert bare["bed_particles"] == 0 and bare["rebounds"] == 3  # nothing on the bare wall holds a stone
    # head-on onto the bare wall the stone leaves at the aggregate-wall pair's restitution,
    # e = exp(-pi beta / sqrt(1 - beta^2)) (first order in dt: within 10 % at the run's dt)
    table = scene_contact_table(cfg, "spray")
    lin = table.pair(table.index("aggregate"), table.index("wall"))
    e = math.exp(-math.pi * lin.beta / math.sqrt(1 - lin.beta**2))
    assert bare["exit_normal_ratio"] == pytest.approx(e, rel=0.1)
    assert bare["exit_speed_ratio"] == pytest.approx(bare["exit_normal_ratio"], rel=0.02)  # no sideways kick
    assert bare["bed_anchored"] == 0 and math.isclose(bare["p_rebound"], 1.0)
    assert bare["bed_aggregate_mm"] == cfg.aggregate_mm
    with open(tmp_path / "impact.csv") as f:
        assert len(list(csv.DictReader(f))) == 1
    assert (tmp_path / "impact.png").stat().st_size > 5000
    with pytest.raises(SettingError, match="--bed-mm"):
        run_impacts(cfg, [5.0], [20.0], [-1.0], 1, tmp_path)


def test_the_bed_mix_is_the_runs_or_the_stones_own(tmp_path):
    """``--bed-mix``: ``run`` builds every bed from the run's mix, ``own`` from the stone's own
    aggregate class (a mortar ball's from the run's); a name outside the two is refused before
    any bed is built."""
    cfg = preset("quick").with_settings({"aggregate_mm": "15"})
    assert bed_config(cfg, 5.0, "run").aggregate_range_mm == (15.0, 15.0)
    own = bed_config(cfg, 5.0, "own")
    assert own.aggregate_range_mm == (5.0, 5.0) and own.spray_distance_m == cfg.spray_distance_m
    assert bed_config(cfg, 0.0, "own").aggregate_range_mm == (15.0, 15.0)
    with pytest.raises(SettingError, match="--bed-mix"):
        run_impacts(cfg, [5.0], [20.0], [10.0], 1, tmp_path, bed_mix="same")
    with pytest.raises(SettingError, match="--trial-ms"):
        run_impacts(cfg, [5.0], [20.0], [10.0], 1, tmp_path, trial_s=2.0)
    assert not (tmp_path / "impact.csv").exists()


@pytest.mark.slow
@pytest.mark.parametrize("place", [0.5, 0.1])
def test_impacts_on_a_bed(tmp_path, place):
    """A bed sprayed first (60-120 s): a bed that is a bed, bonded to the wall, also where the
    jet is placed dilute (place_solid_fraction 0.1, as --params impact-bonds places it)."""
    cfg = preset("quick").with_settings({"relax_cycles": "200", "place_solid_fraction": place})
    (bed,) = run_impacts(cfg, [5.0], [20.0], [10.0], 3, tmp_path, log=lambda *a: None)
    assert bed["bed_particles"] > 50 and 5 <= bed["bed_measured_mm"] <= 20
    # the bed is deposit: bonded to the wall through its bonds (so bonds formed on impact reach it)
    assert bed["bed_anchored"] >= 0.5 * bed["bed_particles"]
    assert 0 <= bed["rebounds"] <= 3 and math.isclose(bed["p_rebound"], bed["rebounds"] / 3)
