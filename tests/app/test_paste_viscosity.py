"""``paste_viscosity_pa_s`` (issue 24): the paste's Stokes drag reaches every pair with paste and
not the stones' own pairs or the nozzle, compiles the term into the scene's simulation only when
set, and is refused outside its range by name."""

import pytest

from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.shotcrete import preset
from taichi_shotcrete.shotcrete.contacts import scene_contact_table
from taichi_shotcrete.shotcrete.store_keys import key_settings


def viscosities(**s):
    cfg = preset("quick").with_settings({k: str(v) for k, v in s.items()})
    out = {}
    for stage in ("relax", "spray"):
        t = scene_contact_table(cfg, stage)
        names = ("mortar", "aggregate", "wall", "nozzle")
        for i, a in enumerate(names[:2]):
            for b in names[i:]:
                out[(stage, a, b)] = t.pair(t.index(a), t.index(b)).viscosity
    return out


def test_the_viscosity_reaches_the_paste_pairs_only():
    off = viscosities()
    assert set(off.values()) == {0.0}
    on = viscosities(paste_viscosity_pa_s=30)
    for (stage, a, b), eta in on.items():
        paste = "mortar" in (a, b) and "nozzle" not in (a, b)
        assert eta == (30.0 if paste else 0.0), (stage, a, b)


def test_the_setting_is_checked_and_keeps_the_stored_runs_keys():
    for bad in ("-1", "2000"):
        with pytest.raises(SettingError, match="paste_viscosity_pa_s"):
            preset("quick").with_settings({"paste_viscosity_pa_s": bad})
    cfg = preset("quick")
    keys = lambda eta: key_settings(cfg.with_settings({"paste_viscosity_pa_s": eta}).as_dict())
    assert keys("0") == key_settings(cfg.as_dict())  # off: the stored runs' keys are unchanged
    assert "paste_viscosity_pa_s" in keys("30")


def test_runs_with_viscosity_are_keyed_anew_for_the_viscous_time_step_bound():
    """Since the time step holds the viscous drag (checks.critical_dt), a run with viscosity is
    not the run stored before: its key gains the marker; a run without keeps its key."""
    cfg = preset("quick")
    assert "viscous_dt_bound" not in key_settings(cfg.as_dict())
    assert key_settings(cfg.with_settings({"paste_viscosity_pa_s": "30"}).as_dict())["viscous_dt_bound"] == 1
