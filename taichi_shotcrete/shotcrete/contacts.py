"""The scene's contact table, built in one place for each stage of a run.

:func:`scene_contact_table` returns the :class:`~taichi_shotcrete.materials.MaterialTable` the
simulation runs with, in this order:

1. the paper's Table 6 (``data/paper_parameters.toml``) read with ``stiffness_unit`` and
   ``strength_unit`` (``config.paper_contact_table``), Table 4's densities replaced by
   ``mortar_density`` and ``aggregate_density``;
2. the calibration scales (``bond_strength_scale`` on every bond's tensile strength and
   cohesion, ``friction_scale`` on every friction coefficient, ``damping_scale`` on every
   damping ratio, capped at 0.99);
3. the nozzle: its own material ("nozzle", steel, no local damping) with the wall's linear
   contact as scaled, and no bonds; ``nozzle_friction`` >= 0 is its friction coefficient
   instead (paste-lubricated steel, not scaled by ``friction_scale``);
4. the paste's damping and friction (``paste_damping_ratio`` on the normal dashpot of every pair with mortar,
   ``aggregate_wall_damping_ratio`` on aggregate-wall, ``aggregate_damping_ratio`` on
   aggregate-aggregate, each -1 for Table 6's; ``dashpot_no_tension``
   on every pair), plasticity (``paste_plastic_ratio``: the plastic spring on every pair with
   mortar) and viscosity (``paste_viscosity_pa_s``: the Stokes drag of ``contact/viscous.py`` on
   every pair with mortar); ``paste_friction`` and ``aggregate_friction``, each -1 for Table 6's x
   ``friction_scale``), the nozzle left as it is;
5. the candidate effects' contact settings (rolling resistance, the cushion's wall ratios, the
   ITZ; ``effect_settings.apply_candidate_contacts``), which leave the nozzle as it is;
6. the bonds' bounds (``bond_rupture_stretch`` s: k̄n = σ̄_c / (s R̄_m), R̄_m the mean mortar
   radius, k̄s in Table 6's ratio; ``bond_max_gap``; either makes the moment arm end at the
   contact point; ``bond_yield``, which needs the gap: bonds held at their strength, not broken),
   formation rule
   (``bond_formation``: ``contact``, ``impact`` with ``bond_impact_overlap``, or ``generation``:
   the batch's bonds are installed at launch by the scene, only wall contacts bond as they form)
   and moment contribution factor (``bond_moment_factor``, -1 for the engine's 1); the paste's
   viscosity across bonds (``bond_viscosity``), hinges (``bond_hinge``) and the time a bond takes
   to reach its strength (``bond_mature_ms``);
7. the stage: ``relax`` (bonds do not form; local damping ``local_damping``), ``spray``
   (bonds form as the rule says for the pairs of Table 6 that bond; ``spray_local_damping``), or
   ``rest`` (as spray, with ``rest_local_damping``).

The simulation is built with one of them and switched between them with
``Simulation.set_materials`` (numbers only, no recompilation).
"""

from __future__ import annotations

import dataclasses

from ..config import paper_contact_table
from ..materials import Material, MaterialTable
from .effect_settings import apply_candidate_contacts
from .settings import SprayConfig

STAGES = ("relax", "spray", "rest")
#: the pairs of Table 6 that bond (pb_* parameters)
BONDING_PAIRS = (("mortar", "mortar"), ("aggregate", "mortar"), ("mortar", "wall"))
NOZZLE_DENSITY = 7800.0  # steel [kg/m^3] (a wall's density is not used)


def mortar_radius_m(c: SprayConfig) -> float:
    """The mean mortar radius [m]: the R_min of the rupture stretch (every pair that bonds has a
    mortar ball as its smaller piece, or one as small)."""
    return 0.5 * (c.mortar_radius_mm[0] + c.mortar_radius_mm[1]) / 1e3


def stage_local_damping(c: SprayConfig, stage: str) -> float:
    """The PFC local damping of mortar and aggregate in a stage."""
    return {"relax": c.local_damping, "spray": c.spray_local_damping, "rest": c.rest_local_damping}[stage]


def scene_contact_table(c: SprayConfig, stage: str = "spray") -> MaterialTable:
    """The scene's contact table in ``stage`` (module docstring)."""
    if stage not in STAGES:
        raise ValueError(f"stage {stage!r}: one of {STAGES}")
    table = paper_contact_table(c.stiffness_unit, c.strength_unit, c.local_damping)
    scale_contact_table(table, c)
    alpha = stage_local_damping(c, stage)
    for name, density in (("mortar", c.mortar_density), ("aggregate", c.aggregate_density)):
        table.materials[table.index(name)] = Material(name, density, alpha)
    # the nozzle is steel, lubricated by paste: the wall's linear contact, no bonds
    table.materials.append(Material("nozzle", NOZZLE_DENSITY, 0.0))
    for other in ("mortar", "aggregate"):
        table.set_pair(other, "nozzle", table.pair(table.index(other), table.index("wall")))
        if c.nozzle_friction >= 0.0:  # the nozzle's own friction, not a calibration scale's
            table.set_pair(other, "nozzle", mu=c.nozzle_friction)
    apply_paste_damping(table, c)
    apply_friction(table, c)
    apply_candidate_contacts(table, c)
    for a, b in BONDING_PAIRS:
        if table.bond(table.index(a), table.index(b)) is None:
            continue
        forms = stage != "relax" and (c.bond_formation != "generation" or "wall" in (a, b))
        table.set_bond(a, b, form_on_contact=forms)
        if c.bond_rupture_stretch > 0:
            # k_n = sigma_c / (s R_min), R_min the mean mortar radius: every bonding pair's smaller piece
            bp = table.bond(table.index(a), table.index(b))
            table.set_bond(a, b, bp.with_rupture_stretch(c.bond_rupture_stretch * mortar_radius_m(c)))
        if c.bond_rupture_stretch > 0 or c.bond_max_gap > 0:
            table.set_bond(a, b, max_gap=c.bond_max_gap, arm_at_contact=True, yields=c.bond_yield)
        if c.bond_formation == "impact":
            table.set_bond(a, b, form_min_overlap=c.bond_impact_overlap, form_to_anchored=True)
        if c.bond_moment_factor >= 0:
            table.set_bond(a, b, mcf=c.bond_moment_factor)
        if c.bond_viscosity:
            table.set_bond(a, b, viscosity=c.paste_viscosity_pa_s)
        if c.bond_hinge:
            table.set_bond(a, b, hinge=True)
        if c.bond_mature_ms > 0:
            table.set_bond(a, b, mature_s=c.bond_mature_ms / 1e3)
    return table


def scale_contact_table(table: MaterialTable, c: SprayConfig) -> None:
    """Apply the calibration scales (``bond_strength_scale``, ``friction_scale``,
    ``damping_scale``) to every pair of the contact table, in place."""
    if (c.bond_strength_scale, c.friction_scale, c.damping_scale) == (1.0, 1.0, 1.0):
        return
    names = table.names
    for a in range(len(names)):
        for b in range(a, len(names)):
            if not table.has_pair(a, b):
                continue
            lin = table.pair(a, b)
            table.set_pair(
                names[a],
                names[b],
                dataclasses.replace(
                    lin,
                    mu=lin.mu * c.friction_scale,
                    beta=min(0.99, lin.beta * c.damping_scale),
                    beta_s=min(0.99, lin.beta_s * c.damping_scale),
                ),
            )
            bp = table.bond(a, b)
            if bp is not None:
                table.set_bond(
                    names[a],
                    names[b],
                    dataclasses.replace(
                        bp, ten=bp.ten * c.bond_strength_scale, coh=bp.coh * c.bond_strength_scale
                    ),
                )


#: the pairs whose normal dashpot ``paste_damping_ratio`` sets (every contact with paste)
PASTE_PAIRS = (("mortar", "mortar"), ("aggregate", "mortar"), ("mortar", "wall"))


def apply_paste_damping(table: MaterialTable, c: SprayConfig) -> None:
    """``paste_damping_ratio``, ``aggregate_wall_damping_ratio``, ``aggregate_damping_ratio``,
    ``paste_plastic_ratio``, ``paste_viscosity_pa_s`` and ``dashpot_no_tension`` on the particle and
    wall pairs, in place
    (the nozzle's pairs keep the wall's as scaled)."""
    ratio = {pair: c.paste_damping_ratio for pair in PASTE_PAIRS}
    ratio[("aggregate", "wall")] = c.aggregate_wall_damping_ratio
    ratio[("aggregate", "aggregate")] = c.aggregate_damping_ratio
    for (a, b), beta in ratio.items():
        ia, ib = table.index(a), table.index(b)
        if beta >= 0 and table.has_pair(ia, ib):
            table.set_pair(a, b, dataclasses.replace(table.pair(ia, ib), beta=beta))
    if c.paste_plastic_ratio > 1.0:
        for a, b in PASTE_PAIRS:
            ia, ib = table.index(a), table.index(b)
            if table.has_pair(ia, ib):
                plastic = dataclasses.replace(table.pair(ia, ib), plastic_ratio=c.paste_plastic_ratio)
                table.set_pair(a, b, plastic)
    if c.paste_viscosity_pa_s > 0.0:
        for a, b in PASTE_PAIRS:
            if table.has_pair(table.index(a), table.index(b)):
                table.set_pair(a, b, viscosity=c.paste_viscosity_pa_s)
    if c.dashpot_no_tension:
        names = [n for n in table.names if n != "nozzle"]
        for i, a in enumerate(names):
            for b in names[i:]:
                ia, ib = table.index(a), table.index(b)
                if table.has_pair(ia, ib):
                    table.set_pair(a, b, dataclasses.replace(table.pair(ia, ib), dp_no_tension=True))


def apply_friction(table: MaterialTable, c: SprayConfig) -> None:
    """``paste_friction`` on every pair with mortar (particles and the target wall) and
    ``aggregate_friction`` on aggregate-aggregate and aggregate-wall, each -1 for Table 6's x
    ``friction_scale`` (not scaled when given), in place; the nozzle keeps its own."""
    mu = {pair: c.paste_friction for pair in PASTE_PAIRS}
    mu[("aggregate", "aggregate")] = mu[("aggregate", "wall")] = c.aggregate_friction
    for (a, b), m in mu.items():
        if m >= 0 and table.has_pair(table.index(a), table.index(b)):
            table.set_pair(a, b, mu=m)
