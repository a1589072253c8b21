"""The scene's settings: the mix they make, how sizes are read, bad values refused by name, each
setting's declaration (unit, range, meaning) and the settings page made from it."""

import math

import numpy as np
import pytest

from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.shotcrete import SprayConfig, preset
from taichi_shotcrete.shotcrete.mix import AGGREGATE, MORTAR, grading, solid_fractions


@pytest.mark.parametrize("agg", ["15", "5", "5-11", "17-25"])
def test_mix_fractions_and_porosity(agg):
    cfg = SprayConfig(aggregate_mm=agg).validate()
    vol = math.pi * 0.0325**2 * cfg.batch_length_m
    r, phase = grading(cfg, vol, np.random.default_rng(3))
    f = solid_fractions(r, phase, vol)
    assert abs(f["mortar_fraction"] - 0.4) < 0.01
    assert abs(f["porosity"] - 0.2) < 0.01
    d_agg = 2e3 * r[phase == AGGREGATE]
    lo, hi = cfg.aggregate_range_mm
    assert d_agg.min() >= lo - 1e-9 and d_agg.max() <= hi + 1e-9
    rm = 1e3 * r[phase == MORTAR]
    assert rm.min() >= 2.0 and rm.max() <= 3.0


def test_aggregate_size_as_radius():
    assert SprayConfig(aggregate_mm="5-11", aggregate_size_is="radius").aggregate_range_mm == (10.0, 22.0)


@pytest.mark.parametrize(
    "key, value, match",
    [
        ("spray_distance_m", "5", "spray_distance_m"),
        ("contraction_angle_deg", "0", "contraction_angle_deg"),
        ("aggregate_mm", "abc", "aggregate_mm"),
        ("spray_distanse_m", "1", "did you mean 'spray_distance_m'"),
        ("stiffness_unit", "psi", "stiffness_unit"),
    ],
)
def test_bad_scene_settings(key, value, match):
    with pytest.raises(SettingError, match=match):
        preset("quick").with_settings({key: value})


#: settings that are refused unless others are set so (``validate``'s companion checks)
NEEDS = {"bond_mature_ms": {"bond_yield": True, "bond_max_gap": 1.0}}


def test_every_setting_is_declared_with_its_unit_range_and_meaning():
    """Each setting's declaration carries a meaning and, for a number, its checked range or
    its allowed values in words; a value just outside the range is refused, one at the edge
    is taken (so the declared range is the one validate checks)."""
    import dataclasses

    for f in dataclasses.fields(SprayConfig):
        md = f.metadata
        assert md["doc"] and md["group"], f.name
        d = f.default
        if isinstance(d, (int, float)) and not isinstance(d, bool):
            assert md["lo"] is not None or md["allowed"], f.name
        if md["lo"] is None:
            continue
        assert md["lo"] <= d <= md["hi"], f.name
        needs = NEEDS.get(f.name, {})  # the settings this one is checked with
        # a pipe that fits the smallest and the largest outlet
        base = SprayConfig(aggregate_mm="5", pipe_radius_mm=150.0, **needs)
        for v in (md["lo"], md["hi"]):
            if f.name in ("angle_speed_coeff_per_deg", "angle_divergence_coeff"):
                continue  # their ends are bounded by the exit speed and divergence they give
            dataclasses.replace(base, **{f.name: v}).validate()
        step = max(abs(md["hi"] - md["lo"]) * 1e-6, 1e-12)
        with pytest.raises(SettingError, match=f"'{f.name}'"):
            dataclasses.replace(SprayConfig(**needs), **{f.name: md["hi"] + step}).validate()


def test_settings_page_is_in_step_with_the_code():
    """docs/settings.md is what ``python3 -m taichi_shotcrete.shotcrete.settings_page`` writes."""
    from pathlib import Path

    from taichi_shotcrete.shotcrete.settings import settings_markdown

    page = Path(__file__).resolve().parents[2] / "docs" / "settings.md"
    assert page.read_text() == settings_markdown(), "regenerate docs/settings.md (see its first lines)"


def test_from_dict_reads_what_as_dict_writes():
    import json

    cfg = preset("quick").with_settings({"mortar_radius_mm": "2.2,2.8", "aggregate_mm": "5-11"})
    back = SprayConfig.from_dict(json.loads(json.dumps(cfg.as_dict())))
    assert back == cfg and isinstance(back.mortar_radius_mm, tuple)
