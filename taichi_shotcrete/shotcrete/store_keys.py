"""Which settings enter a stored run's key, and the model revision.

The batch executor (``batch/executor.py``) stores every finished run under a hash of its
settings, seed and backend; what the scene's settings mean for that hash is said here.
"""

from __future__ import annotations

#: What a run computes from its settings and seed, as a number: bump it when the code changes
#: a run's result without adding a setting, so stored runs of the old code are not reused
#: (``CHANGELOG.md`` lists the revisions).  Keys hash the revision from revision 2 on;
#: revision 1 keys (every run stored before the revision existed) hash the settings, seed and
#: backend alone.  A change that comes with a new setting changes the keys anyway (the settings
#: dict holds every setting): the "late" rule came with ``late_speed_m_s``.
MODEL_REVISION = 3

#: Settings added after runs were first stored, with the value that leaves a run as it was
#: (an effect switched off).  At that value they are left out of the key, so adding a
#: setting does not orphan the stored runs that do not use it.
ADDED_SETTINGS_OFF = {
    "itz_bond_scale": 1.0,
    "bond_rupture_stretch": 0.0,
    "bond_max_gap": 0.0,
    "bond_yield": False,
    "bond_formation": "contact",
    "bond_impact_overlap": 0.02,
    "stop_rule": "rest",
    "spray_mode": "batch",
    "paste_damping_ratio": -1.0,
    "aggregate_wall_damping_ratio": -1.0,
    "aggregate_damping_ratio": -1.0,
    "bond_moment_factor": -1.0,
    "dashpot_no_tension": False,
    "paste_plastic_ratio": 1.0,
    "sleep_speed_m_s": 0.0,
    "feed_clear_fraction": 0.0,
    "nozzle_friction": -1.0,
    "feed_wait": "pipe",
    "paste_friction": -1.0,
    "aggregate_friction": -1.0,
    "paste_viscosity_pa_s": 0.0,
    "sleep_force_ratio": 0.0,
    "sleep_audit_every": 0,
    "feed_deposit_damping": False,
    "bond_viscosity": False,
    "bond_hinge": False,
    "bond_mature_ms": 0.0,
}

#: Settings that do nothing while another setting is at a value (``{setting: (other, value)}``):
#: then they are left out of the key, so changing them does not orphan the stored runs.
INERT_WHILE = {
    "stop_bracket_pp": ("stop_rule", "rest"),
    "feed_rate_kg_s": ("spray_mode", "batch"),
    "spray_mass_kg": ("spray_mode", "batch"),
    "feed_clear_fraction": ("spray_mode", "batch"),
    "feed_wait": ("spray_mode", "batch"),
    "stop_cap_s": ("stop_rule", "rest"),
    "deposit_damping_delay_s": ("deposit_local_damping", 0.0),
    "deposit_layer_m": ("deposit_local_damping", 0.0),
    "wake_speed_m_s": ("sleep_speed_m_s", 0.0),
    "sleep_force_ratio": ("sleep_speed_m_s", 0.0),
    "sleep_audit_every": ("sleep_speed_m_s", 0.0),
}

#: Settings that do nothing while the other settings are so that ``test(cfg)`` holds
#: (``{setting: (off value, test)}``): then the key holds their off value (a setting of
#: ``ADDED_SETTINGS_OFF`` whose off value that is is left out), so the run is the stored run
#: without them.  The angle coupling's exit speed, speed_m_s (1 + k (angle -
#: angle_ref_deg)), is speed_m_s exactly at the reference angle, whatever k is.
OFF_WHEN = {
    "angle_speed_coeff_per_deg": (
        0.0,
        lambda cfg: cfg.get("contraction_angle_deg") == cfg.get("angle_ref_deg"),
    ),
    # the deposit is damped during the feed anyway with sleeping on, and there is no feed or no
    # deposit damping otherwise: then the run is the one stored before the setting existed
    "feed_deposit_damping": (
        False,
        lambda cfg: (
            cfg.get("spray_mode", "batch") != "continuous"
            or cfg.get("sleep_speed_m_s", 0.0) > 0.0
            or cfg.get("deposit_local_damping", 0.0) <= 0.0
        ),
    ),
}


#: Code changes that alter only the runs whose settings satisfy ``test(cfg)``
#: (``{marker: test}``): their keys gain ``marker`` = 1, so those runs stored before the change
#: are run again and every other stored run is still found.  ``viscous_dt_bound``: the time step
#: holds the paste's viscous drag since stop 40 (``checks.critical_dt``); before, a paste of
#: more than about 50 Pa s ran at a step that could shake its deposit off the wall.
REVISED_WHEN = {
    "viscous_dt_bound": lambda cfg: cfg.get("paste_viscosity_pa_s", 0.0) > 0.0,
}


def key_settings(cfg: dict) -> dict:
    """The settings that enter a run's store key: those that can change its result."""
    out = {
        k: v
        for k, v in cfg.items()
        if not (k in ADDED_SETTINGS_OFF and v == ADDED_SETTINGS_OFF[k])
        and not (k in INERT_WHILE and cfg.get(INERT_WHILE[k][0]) == INERT_WHILE[k][1])
    }
    for k, (off, test) in OFF_WHEN.items():
        if k in out and test(cfg):
            out[k] = off
            if k in ADDED_SETTINGS_OFF and off == ADDED_SETTINGS_OFF[k]:
                del out[k]  # a setting added later, at its old behaviour: left out as above
    for marker, test in REVISED_WHEN.items():
        if test(cfg):
            out[marker] = 1
    return out
