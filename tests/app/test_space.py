"""Calibration spaces (``calibration/space.py``; issue 25 item 1): the physical parameters'
priors are valid settings with units and reasons, the paste's and the stones' friction reach
their pairs and not the nozzle, and ``--space`` / ``--param`` choose what is fitted."""

import argparse

import pytest

from taichi_shotcrete.calibration.space import PHYSICAL, TABLE6_PASTE_TENSILE_PA, space_params
from taichi_shotcrete.calibration.surrogate import DEFAULT_PARAMS
from taichi_shotcrete.cli.common import fit_params
from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.shotcrete import preset
from taichi_shotcrete.shotcrete.contacts import scene_contact_table
from taichi_shotcrete.shotcrete.settings import SprayConfig


def test_every_prior_is_a_valid_setting_with_a_unit_and_a_reason():
    fields = SprayConfig.__dataclass_fields__
    assert len(PHYSICAL) == 8
    for p in PHYSICAL:
        q = p.param
        md = fields[q.name].metadata
        assert md["lo"] <= q.lo < q.hi <= md["hi"], q.name  # inside the setting's declared range
        for v in (q.lo, q.hi):
            preset("quick").with_settings({q.name: str(v)})
        assert p.unit and p.quantity and len(p.reason) > 20
    # the paste bond's prior is 0.3-100 kPa of tensile strength, Table 6's mortar-mortar read in Pa
    t = scene_contact_table(preset("quick"), "spray")
    assert preset("quick").strength_unit == "Pa"
    assert t.bond(t.index("mortar"), t.index("mortar")).ten == pytest.approx(TABLE6_PASTE_TENSILE_PA)
    bs = next(p.param for p in PHYSICAL if p.param.name == "bond_strength_scale")
    assert bs.lo * TABLE6_PASTE_TENSILE_PA == pytest.approx(300.0) and bs.hi * 6e4 == pytest.approx(1e5)


def test_paste_and_aggregate_friction_reach_their_pairs_and_not_the_nozzle():
    def mus(**s):
        t = scene_contact_table(preset("quick").with_settings({k: str(v) for k, v in s.items()}), "spray")
        names = ("mortar", "aggregate", "wall", "nozzle")
        return {(a, b): t.pair(t.index(a), t.index(b)).mu for i, a in enumerate(names[:2]) for b in names[i:]}

    old = mus(friction_scale=2.0)
    new = mus(friction_scale=2.0, paste_friction=0.07, aggregate_friction=0.45)
    for pair in (("mortar", "mortar"), ("mortar", "aggregate"), ("mortar", "wall")):
        assert new[pair] == 0.07  # not scaled
    for pair in (("aggregate", "aggregate"), ("aggregate", "wall")):
        assert new[pair] == 0.45
    for pair in (("mortar", "nozzle"), ("aggregate", "nozzle")):
        assert new[pair] == old[pair] == pytest.approx(2.0 * {"mortar": 0.1, "aggregate": 0.3}[pair[0]])
    assert mus() == mus(paste_friction=-1, aggregate_friction=-1)
    with pytest.raises(SettingError, match="paste_friction"):
        preset("quick").with_settings({"paste_friction": "-0.2"})


def test_space_and_param_choose_what_is_fitted():
    ns = lambda **kw: argparse.Namespace(**({"param": None, "space": None} | kw))
    assert fit_params(ns()) == list(DEFAULT_PARAMS) == space_params("scales")
    phys = fit_params(ns(space="physical"))
    assert [p.name for p in phys] == [p.param.name for p in PHYSICAL]
    # --param alone replaces the default space, as before; beside --space it replaces by name or adds
    only = fit_params(ns(param=["bond_rupture_stretch=0.1:0.5"]))
    assert [p.name for p in only] == ["bond_rupture_stretch"]
    mixed = fit_params(ns(space="physical", param=["bond_rupture_stretch=0.1:0.5", "rolling_friction=0:0.3"]))
    assert len(mixed) == 9 and mixed[-1].name == "rolling_friction"
    brs = next(p for p in mixed if p.name == "bond_rupture_stretch")
    assert (brs.lo, brs.hi) == (0.1, 0.5)
    with pytest.raises(SettingError, match="--space"):
        space_params("everything")
