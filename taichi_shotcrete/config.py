"""Contact tables from TOML, validated, with an explicit unit interpretation.

The table has one section per material pair, in the shape of the paper's Table 6
(``data/paper_parameters.toml``)::

    [contacts.mortar_mortar]
    kn = 1e3        # linear normal stiffness
    ks = 1e2        # linear shear stiffness
    mu = 0.1        # friction
    beta = 0.5      # critical damping ratio (normal)
    pb_kn = 2e4     # parallel-bond normal stiffness
    pb_ks = 1e4     # parallel-bond shear stiffness
    pb_ten = 6e4    # bond tensile strength
    pb_coh = 3e4    # bond cohesion
    lambda = 0.5    # bond radius multiplier ("contact radius")

Optional keys: ``beta_s`` (shear damping ratio, default 0), ``dp_no_tension`` (bool),
``emod``/``kratio`` (stiffness from a modulus), ``rolling_friction`` (rolling resistance
mu_r, default 0: off), ``plastic_ratio`` (unloading over loading stiffness of the plastic
spring, default 1: elastic), ``pb_fa`` (bond friction angle [deg], default 0), ``mcf`` (moment
contribution factor, default 1), ``form_on_contact`` (default true), ``pb_max_gap`` (g_max /
R_min, default 0: none), ``pb_arm_at_contact`` (default false), ``pb_form_min_overlap``
(overlap / R_min a contact needs to bond, default 0), ``pb_form_to_anchored`` (bond only to a
wall or an anchored particle, default false), ``pb_yields`` (default false), ``pb_viscosity``
(the paste's viscosity across the bond [Pa s], default 0), ``pb_hinge`` (the bond carries no
moment, default false), ``pb_mature_s`` (the time its strength takes to grow to full [s], default
0); ``materials.ParallelBond`` says what
each does.
A pair with any ``pb_*`` key has a parallel bond and needs all four of pb_kn, pb_ks, pb_ten,
pb_coh; ``lambda`` defaults to 1 (Table 6 prints none for mortar-wall).

Units.  Table 6 prints no units.  ``stiffness_unit`` and ``strength_unit`` say how to read the
numbers: linear stiffness in N/m (or kN/m, MN/m), bond stiffness in the matching Pa/m
(kPa/m, MPa/m), strengths in Pa (kPa, MPa).  The default reads them literally as SI.  What that
means physically, for a 2.5 mm mortar ball (m = 9.8e-5 kg) at 20 m/s:

* kn = 1e3 N/m (SI): the largest overlap of a head-on impact, v sqrt(m/kn), is 6.3 mm, more
  than the ball's diameter: it passes through a neighbour.  Read as kN/m (1e6 N/m) it is
  0.20 mm (8 % of R); as MN/m, 6 um.
* pb_ten = 6e4 Pa (SI) on R̄ = 0.5 x 2.5 mm: the bond holds 0.29 N, about 300 times the ball's
  weight; fresh mortar's yield stress is of order 1e2-1e3 Pa, so SI strengths are the
  physically plausible reading, while SI stiffnesses are far too soft.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

from .errors import SettingError
from .materials import LinearContact, Material, MaterialTable, ParallelBond, did_you_mean

STIFFNESS_UNITS = {"N/m": 1.0, "kN/m": 1e3, "MN/m": 1e6}
STRENGTH_UNITS = {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6}

LINEAR_KEYS = {
    "kn",
    "ks",
    "mu",
    "beta",
    "beta_s",
    "dp_no_tension",
    "emod",
    "kratio",
    "rolling_friction",
    "plastic_ratio",
}
BOND_KEYS = {
    "pb_kn",
    "pb_ks",
    "pb_ten",
    "pb_coh",
    "pb_fa",
    "lambda",
    "mcf",
    "form_on_contact",
    "pb_max_gap",
    "pb_arm_at_contact",
    "pb_form_min_overlap",
    "pb_form_to_anchored",
    "pb_yields",
    "pb_viscosity",
    "pb_hinge",
    "pb_mature_s",
}
#: bond keys that say how a bond forms, not that the pair has one
BOND_FORM_KEYS = (
    "lambda",
    "mcf",
    "form_on_contact",
    "pb_max_gap",
    "pb_arm_at_contact",
    "pb_form_min_overlap",
    "pb_form_to_anchored",
    "pb_yields",
    "pb_viscosity",
    "pb_hinge",
    "pb_mature_s",
)
REQUIRED_LINEAR = ("kn", "ks", "mu", "beta")
REQUIRED_BOND = ("pb_kn", "pb_ks", "pb_ten", "pb_coh")


def package_data(name: str) -> Path:
    """Path of a data file shipped inside the package (``taichi_shotcrete/data``)."""
    p = Path(__file__).parent / "data" / name
    if not p.exists():
        raise SettingError(
            "data file", name, "one of " + ", ".join(sorted(x.name for x in p.parent.iterdir()))
        )
    return p


def read_toml(source) -> dict:
    """A TOML file path or an already-parsed dict."""
    if isinstance(source, dict):
        return source
    path = Path(source)
    if not path.exists():
        raise SettingError("contacts file", str(path), "an existing TOML file")
    with open(path, "rb") as f:
        return tomllib.load(f)


def _number(section: str, key: str, value, lo: float = 0.0) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SettingError(f"{section}.{key}", value, "a number")
    v = float(value)
    if not (math.isfinite(v) and v >= lo):
        raise SettingError(f"{section}.{key}", value, f"a finite number >= {lo}")
    return v


def contact_table(
    source,
    materials: list[Material],
    stiffness_unit: str = "N/m",
    strength_unit: str = "Pa",
    max_materials: int = 8,
) -> MaterialTable:
    """Build a :class:`MaterialTable` from the ``[contacts.<a>_<b>]`` sections of a TOML table.

    Args:
        source: TOML path or parsed dict (with a top-level ``contacts`` table).
        materials: the materials the pair names refer to (e.g. aggregate, mortar, wall).
        stiffness_unit: how to read kn, ks (and pb_kn, pb_ks per metre): N/m, kN/m or MN/m.
        strength_unit: how to read pb_ten, pb_coh: Pa, kPa or MPa.

    Raises:
        SettingError: unknown pair, material or key (with a suggestion), missing value,
            negative or non-numeric value, unknown unit.
    """
    if stiffness_unit not in STIFFNESS_UNITS:
        raise SettingError("stiffness_unit", stiffness_unit, " or ".join(STIFFNESS_UNITS))
    if strength_unit not in STRENGTH_UNITS:
        raise SettingError("strength_unit", strength_unit, " or ".join(STRENGTH_UNITS))
    ks_ = STIFFNESS_UNITS[stiffness_unit]
    ss_ = STRENGTH_UNITS[strength_unit]
    data = read_toml(source)
    if "contacts" not in data or not isinstance(data["contacts"], dict):
        raise SettingError("contacts", None, "a [contacts.<a>_<b>] table per material pair")
    table = MaterialTable(list(materials), max_materials=max_materials)
    names = table.names
    pair_names = [f"{a}_{b}" for i, a in enumerate(names) for b in names[i:]]
    pair_names += [f"{b}_{a}" for i, a in enumerate(names) for b in names[i + 1 :]]
    for pair, sec in data["contacts"].items():
        section = f"contacts.{pair}"
        if pair not in pair_names:
            raise SettingError(
                "contacts", pair, f"a pair of {', '.join(names)} as <a>_<b>", did_you_mean(pair, pair_names)
            )
        a, b = next((x, y) for x in names for y in names if f"{x}_{y}" == pair)
        if not isinstance(sec, dict):
            raise SettingError(section, sec, "a table of contact parameters")
        for k in sec:
            if k not in LINEAR_KEYS | BOND_KEYS:
                raise SettingError(
                    f"{section}.{k}",
                    sec[k],
                    "one of " + ", ".join(sorted(LINEAR_KEYS | BOND_KEYS)),
                    did_you_mean(k, LINEAR_KEYS | BOND_KEYS),
                )
        for k in REQUIRED_LINEAR:
            if k not in sec:
                raise SettingError(f"{section}.{k}", None, "a value (it is required)")
        lin = dict(
            kn=_number(section, "kn", sec["kn"]) * ks_,
            ks=_number(section, "ks", sec["ks"]) * ks_,
            mu=_number(section, "mu", sec["mu"]),
            beta=_number(section, "beta", sec["beta"]),
            beta_s=_number(section, "beta_s", sec.get("beta_s", 0.0)),
            dp_no_tension=bool(sec.get("dp_no_tension", False)),
            emod=_number(section, "emod", sec.get("emod", 0.0)),
            kratio=_number(section, "kratio", sec.get("kratio", 1.0)),
            rolling_friction=_number(section, "rolling_friction", sec.get("rolling_friction", 0.0)),
            plastic_ratio=_number(section, "plastic_ratio", sec.get("plastic_ratio", 1.0)),
        )
        table.set_pair(a, b, LinearContact(**lin))
        if any(k in sec for k in BOND_KEYS if k not in BOND_FORM_KEYS):
            for k in REQUIRED_BOND:
                if k not in sec:
                    raise SettingError(
                        f"{section}.{k}",
                        None,
                        "a value: a pair with a parallel bond needs " + ", ".join(REQUIRED_BOND),
                    )
            table.set_bond(
                a,
                b,
                ParallelBond(
                    kn=_number(section, "pb_kn", sec["pb_kn"]) * ks_,
                    ks=_number(section, "pb_ks", sec["pb_ks"]) * ks_,
                    ten=_number(section, "pb_ten", sec["pb_ten"]) * ss_,
                    coh=_number(section, "pb_coh", sec["pb_coh"]) * ss_,
                    fa_deg=_number(section, "pb_fa", sec.get("pb_fa", 0.0)),
                    lam=_number(section, "lambda", sec.get("lambda", 1.0)),
                    mcf=_number(section, "mcf", sec.get("mcf", 1.0)),
                    form_on_contact=bool(sec.get("form_on_contact", True)),
                    max_gap=_number(section, "pb_max_gap", sec.get("pb_max_gap", 0.0)),
                    arm_at_contact=bool(sec.get("pb_arm_at_contact", False)),
                    form_min_overlap=_number(
                        section, "pb_form_min_overlap", sec.get("pb_form_min_overlap", 0.0)
                    ),
                    form_to_anchored=bool(sec.get("pb_form_to_anchored", False)),
                    yields=bool(sec.get("pb_yields", False)),
                    viscosity=_number(section, "pb_viscosity", sec.get("pb_viscosity", 0.0)),
                    hinge=bool(sec.get("pb_hinge", False)),
                    mature_s=_number(section, "pb_mature_s", sec.get("pb_mature_s", 0.0)),
                ),
            )
    return table


def paper_materials(local_damping: float = 0.7) -> list[Material]:
    """Aggregate, mortar and wall with the paper's Table 4 densities and damping."""
    p = read_toml(package_data("paper_parameters.toml"))["particle_properties"]
    return [
        Material("aggregate", float(p["aggregate"]["density"]), local_damping),
        Material("mortar", float(p["mortar"]["density"]), local_damping),
        Material("wall", 2500.0, 0.0),
    ]


def paper_contact_table(
    stiffness_unit: str = "N/m", strength_unit: str = "Pa", local_damping: float = 0.7
) -> MaterialTable:
    """The paper's Table 6 under the given unit interpretation."""
    return contact_table(
        package_data("paper_parameters.toml"), paper_materials(local_damping), stiffness_unit, strength_unit
    )
