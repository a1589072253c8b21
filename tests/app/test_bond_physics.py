"""The scene's bonds: the rupture stretch, the maximum gap and the formation rule reach the
contact table; ``shotcrete bonds`` gives their closed forms and the capture margins; the
PFC-faithful parameter set; short sprays with each formation rule."""

import json
import math
import subprocess
import sys

import pytest

from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.shotcrete import preset
from taichi_shotcrete.shotcrete.bond_report import bond_report, restitution
from taichi_shotcrete.shotcrete.contacts import BONDING_PAIRS, mortar_radius_m, scene_contact_table


def _bond(table, a, b):
    return table.bond(table.index(a), table.index(b))


def test_rupture_stretch_and_gap_reach_every_bonding_pair():
    c = preset("quick").with_settings(
        {"bond_rupture_stretch": "0.2", "bond_max_gap": "0.3", "bond_strength_scale": "5"}
    )
    t, t0 = scene_contact_table(c, "spray"), scene_contact_table(preset("quick"), "spray")
    for a, b in BONDING_PAIRS:
        bp, b0 = _bond(t, a, b), _bond(t0, a, b)
        assert bp.rupture_stretch() == pytest.approx(0.2 * mortar_radius_m(c), rel=1e-12)
        assert bp.ten == pytest.approx(5 * b0.ten) and bp.ks / bp.kn == pytest.approx(b0.ks / b0.kn)
        assert bp.max_gap == 0.3 and bp.arm_at_contact and bp.form_on_contact
    # the defaults leave Table 6's bonds as read
    for a, b in BONDING_PAIRS:
        b0 = _bond(t0, a, b)
        assert (b0.max_gap, b0.arm_at_contact, b0.form_min_overlap, b0.form_to_anchored) == (
            0.0,
            False,
            0.0,
            False,
        )


def test_formation_rules_in_the_table():
    imp = scene_contact_table(preset("quick").with_settings({"bond_formation": "impact"}), "spray")
    gen = scene_contact_table(preset("quick").with_settings({"bond_formation": "generation"}), "spray")
    relax = scene_contact_table(preset("quick").with_settings({"bond_formation": "impact"}), "relax")
    for a, b in BONDING_PAIRS:
        bi, bg, br = _bond(imp, a, b), _bond(gen, a, b), _bond(relax, a, b)
        assert bi.form_on_contact and bi.form_to_anchored and bi.form_min_overlap == 0.02
        assert bg.form_on_contact == ("wall" in (a, b))  # generation: only wall contacts bond as they form
        assert not br.form_on_contact  # nothing bonds while the batch relaxes
    with pytest.raises(SettingError, match="bond_formation"):
        preset("quick").with_settings({"bond_formation": "impakt"})


def test_bond_report_closed_forms():
    """At the old default fit (bond x 37.66, kN/m and Pa) the report gives the audit's figures:
    mortar-mortar 113 mm of stretch, aggregate-mortar 226 mm; E_c = F_c delta_b / 2; the
    margin = E_c / (m (e v)^2 / 2)."""
    c = preset("default").with_settings({"bond_strength_scale": "37.66"})
    rep = bond_report(c)
    mm, am = rep["bonds"]["mortar-mortar"], rep["bonds"]["aggregate-mortar"]
    assert mm["rupture_stretch_mm"] == pytest.approx(112.98, rel=1e-3)
    assert am["rupture_stretch_mm"] == pytest.approx(225.96, rel=1e-3)
    for b in rep["bonds"].values():
        assert b["energy_capacity_j"] == pytest.approx(
            0.5 * b["force_capacity_n"] * b["rupture_stretch_mm"] / 1e3
        )
    stone = next(x for x in rep["captures"] if x["particle"] == "15 mm stone" and x["surface"] == "deposit")
    m = 2500.0 * math.pi * 0.015**3 / 6
    e = restitution(scene_contact_table(c).pair(1, 0).beta)  # aggregate-mortar
    assert stone["capture_margin"] == pytest.approx(
        am["energy_capacity_j"] / (0.5 * m * (e * 20.0) ** 2), rel=1e-9
    )
    bare = next(x for x in rep["captures"] if x["particle"] == "15 mm stone" and x["surface"] == "bare wall")
    assert bare["bond"] is None and bare["capture_margin"] == 0.0
    # a physical stretch: the capacity falls with it (E_c = sigma A s R / 2)
    phys = bond_report(c.with_settings({"bond_rupture_stretch": "0.2"}))["bonds"]["mortar-mortar"]
    assert phys["rupture_stretch_over_rmin"] == pytest.approx(0.2)
    assert phys["energy_capacity_j"] == pytest.approx(mm["energy_capacity_j"] * 0.2 * 2.5 / 112.98, rel=1e-3)


def test_bonds_command_json_and_the_pfc_faithful_set():
    p = subprocess.run(
        [sys.executable, "-m", "taichi_shotcrete.cli", "bonds", "--params", "pfc-faithful", "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    rep = json.loads(p.stdout)
    assert rep["settings"]["bond_formation"] == "generation" and rep["settings"]["stiffness_unit"] == "N/m"
    # Table 6 read literally: a mortar-mortar bond stretches about 3 m before it breaks
    assert rep["bonds"]["mortar-mortar"]["rupture_stretch_mm"] == pytest.approx(3000.0, rel=1e-9)


def test_the_impact_bonds_set_has_the_itz_as_strong_as_the_paste():
    """--params impact-bonds: every shipped set reads and validates; in this one the
    aggregate-mortar bond holds what a mortar-mortar bond holds (the ITZ ratio 1), each bond
    reaches its strength at half the smaller radius and then yields until its surfaces are one
    smaller radius apart, and the deposit sleeps."""
    from types import SimpleNamespace

    from taichi_shotcrete.cli.common import PACKAGED_PARAMS, preset_with_params

    for name in PACKAGED_PARAMS:
        for quick in (True, False):
            preset_with_params(SimpleNamespace(quick=quick, params=name)).validate()
    c = preset_with_params(SimpleNamespace(quick=True, params="impact-bonds"))
    assert c.spray_mode == "continuous" and c.sleep_speed_m_s > 0 and c.bond_formation == "impact"
    b = bond_report(c)["bonds"]
    am, mm = b["aggregate-mortar"], b["mortar-mortar"]
    assert am["energy_capacity_j"] == pytest.approx(mm["energy_capacity_j"], rel=1e-9)
    assert am["rupture_stretch_over_rmin"] == pytest.approx(0.5) == mm["rupture_stretch_over_rmin"]
    assert c.bond_yield and c.bond_max_gap == 1.0 and am["yields"] and mm["yields"]
    # a yielding bond takes sigma_c A (g R - delta/2): with g = 1, delta = 0.5 R three times the
    # brittle sigma_c A delta/2
    brittle = bond_report(c.with_settings({"bond_yield": False}))["bonds"]["mortar-mortar"]
    assert mm["energy_capacity_j"] == pytest.approx(3.0 * brittle["energy_capacity_j"], rel=1e-9)


def test_bond_yield_reaches_every_bonding_pair_with_its_energy_capacity():
    """bond_yield needs a maximum gap (named error); it makes every bonding pair yield; the
    report's capacity is F_c (g R - delta_b / 2), and a brittle bond parted by its gap before
    its strength takes k A (g R)^2 / 2."""
    with pytest.raises(SettingError, match="bond_max_gap"):
        preset("quick").with_settings({"bond_yield": "true"})
    c = preset("default").with_settings(
        {
            "bond_rupture_stretch": "0.5",
            "bond_max_gap": "1",
            "bond_yield": "true",
            "bond_strength_scale": "37.7",
        }
    )
    t = scene_contact_table(c, "spray")
    assert all(_bond(t, a, b).yields for a, b in BONDING_PAIRS)
    assert not any(_bond(scene_contact_table(preset("default")), a, b).yields for a, b in BONDING_PAIRS)
    r = mortar_radius_m(c)
    for b in bond_report(c)["bonds"].values():
        assert b["yields"]
        fc, stretch = b["force_capacity_n"], b["rupture_stretch_mm"] / 1e3
        assert b["energy_capacity_j"] == pytest.approx(fc * (1.0 * r - 0.5 * stretch), rel=1e-12)
    short = bond_report(c.with_settings({"bond_yield": "false", "bond_max_gap": "0.2"}))["bonds"]
    for b in short.values():
        assert b["energy_capacity_j"] == pytest.approx(0.5 * b["kn_area_n_m"] * (0.2 * r) ** 2, rel=1e-12)


@pytest.mark.parametrize("formation", ["impact", "generation", "impact-yield"])
def test_a_short_spray_with_each_formation_rule(formation):
    from taichi_shotcrete.shotcrete.scene import SprayScene

    yields = formation.endswith("-yield")
    formation = formation.removesuffix("-yield")
    cfg = preset("quick").with_settings(
        {
            "bond_yield": str(yields).lower(),
            "bond_formation": formation,
            "bond_rupture_stretch": "0.2",
            "bond_max_gap": "0.5",
            "bond_strength_scale": "200",
            "spray_distance_m": "0.2",
            "batch_length_m": "0.01",
            "relax_cycles": "300",
            "max_time_s": "0.06",
        }
    )
    sc = SprayScene(cfg, seed=1)
    out = sc.run()
    b = out["bonds"]
    assert set(b) >= {"formed", "intact", "broken_tension", "broken_shear", "broken_gap"}
    assert 0 <= out["rebound_pct"] <= 100
    if yields:  # a yielding bond breaks only by its gap
        assert b["broken_tension"] == 0 and b["broken_shear"] == 0
    if formation == "generation":
        assert sc.generation_bonds > 0 and b["formed"] >= sc.generation_bonds
    else:
        anchored = sc.sim.state.anchored.to_numpy()[: len(sc.r)]
        assert b["formed"] == 0 or anchored.any()  # impact: what bonds is anchored to the wall


def test_paste_damping_reaches_the_paste_pairs_and_not_the_nozzle():
    base = preset("quick")
    c = base.with_settings(
        {
            "paste_damping_ratio": "0.8",
            "aggregate_wall_damping_ratio": "0.2",
            "aggregate_damping_ratio": "0.6",
            "dashpot_no_tension": "true",
        }
    )
    t, t0 = scene_contact_table(c, "spray"), scene_contact_table(base, "spray")

    def pair(table, a, b):
        return table.pair(table.index(a), table.index(b))

    for a, b in (("mortar", "mortar"), ("aggregate", "mortar"), ("mortar", "wall")):
        assert pair(t, a, b).beta == 0.8 and pair(t, a, b).dp_no_tension
    assert pair(t, "aggregate", "wall").beta == 0.2
    assert pair(t, "aggregate", "aggregate").beta == 0.6
    assert pair(t0, "aggregate", "aggregate").beta == 0.3  # Table 6
    for a in ("mortar", "aggregate"):  # the nozzle keeps the wall's contact as Table 6 gives it
        assert pair(t, a, "nozzle") == pair(t0, a, "nozzle")
    off = scene_contact_table(base.with_settings({"paste_damping_ratio": "-1"}), "spray")
    assert off.pair(0, 1) == t0.pair(0, 1)
    for bad in ("-0.5", "1.0"):
        with pytest.raises(SettingError, match="paste_damping_ratio"):
            base.with_settings({"paste_damping_ratio": bad})


@pytest.mark.parametrize("beta", [0.5, 0.8])
def test_a_mortar_ball_on_the_wall_bounces_as_the_paste_damping_says(beta):
    """A mortar ball dropped normal to the wall in the scene's relax table (no bonds): the
    measured restitution is the linear spring-dashpot's e = exp(-pi beta / sqrt(1 - beta^2))."""
    import numpy as np

    from taichi_shotcrete.simulation import Simulation
    from taichi_shotcrete.walls import Plane

    c = preset("quick").with_settings({"paste_damping_ratio": str(beta)})
    r = 2.5e-3
    sim = Simulation(
        scene_contact_table(c, "relax"),
        ((-0.05, -0.02, -0.02), (0.01, 0.02, 0.02)),
        capacity=1,
        radius_range=(r, r),
        max_walls=1,
        max_bonds=1,
    )
    sim.add_wall(Plane((0.0, 0.0, 0.0), (-1.0, 0.0, 0.0), "wall"))
    sim.add_particles([[-r - 1e-5, 0.0, 0.0]], r, "mortar")
    sim.prepare()
    # the dashpot's restitution converges at first order in dt (at the scene's half critical
    # step it is 0.13 for beta 0.5 and 0.002 for 0.8): a fine step for the closed form
    sim.set_dt(0.01 * sim.critical_dt()[0])
    sim.state.alpha_p.fill(0.0)  # no local damping: the dashpot alone
    sim.state.v.from_numpy(np.array([[1.0, 0.0, 0.0]]))
    sim.run(until=sim.time + 2e-3)
    e = -float(sim.state.v.to_numpy()[0, 0])
    assert e == pytest.approx(restitution(beta), rel=0.04)


def test_bond_moment_factor_reaches_every_bonding_pair():
    c = preset("quick").with_settings({"bond_moment_factor": "0"})
    t, t0 = scene_contact_table(c, "spray"), scene_contact_table(preset("quick"), "spray")
    for a, b in BONDING_PAIRS:
        assert _bond(t, a, b).mcf == 0.0 and _bond(t0, a, b).mcf == 1.0
    with pytest.raises(SettingError, match="bond_moment_factor"):
        preset("quick").with_settings({"bond_moment_factor": "-0.5"})
