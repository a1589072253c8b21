"""Is a parameter set physical?  The bonds of the scene's contact table, in closed form.

For each pair of Table 6 that bonds (``shotcrete bonds``), with R_min the mean mortar radius
(every bonding pair has a mortar ball, the smaller piece or as small as any):

* R̄ = λ̄ R_min, Ā = π R̄²; the bond's normal stiffness k̄n (as read, or σ̄_c / (s R_min) with a
  rupture stretch s, ``bond_rupture_stretch``) and k̄n Ā [N/m];
* the rupture stretch δ_b = σ̄_c / k̄n [mm] (pure tension) and δ_b / R_min;
* the force capacity F_c = σ̄_c Ā [N] (tension) and c̄ Ā (shear);
* the energy capacity [J]: the work one bond takes to break in tension, E_c = F_c δ_b / 2
  (σ̄_c² Ā / (2 k̄n)); with a maximum gap g R_min below δ_b, k̄n Ā (g R_min)² / 2; a bond that
  yields (``bond_yield``) is held at F_c from δ_b to g R_min, E_c = F_c (g R_min - δ_b / 2)
  (the ``bond_yield_tension`` verification case measures it);
* the period 2π √(m / (k̄n Ā)) of a mortar ball swinging on one bond [ms].

The capture margin of a particle (a mortar ball, a 5, 15 or 25 mm stone) on a surface (the bare
wall, the deposit) is E_c of the bond it would form there over the kinetic energy it keeps after
the impact at the exit speed, ½ m (e v)², e = exp(-π β / √(1 - β²)) the restitution of that
surface's linear contact (``docs/physics.md`` §1): a margin far above 1 captures anything that
touches, far below 1 holds nothing that bounces; no bond (a stone on the bare wall) is 0.
"""

from __future__ import annotations

import math

from .contacts import BONDING_PAIRS, scene_contact_table
from .settings import SprayConfig

STONES_MM = (5.0, 15.0, 25.0)


def restitution(beta: float) -> float:
    """Normal restitution of the linear spring-dashpot: e = exp(-π β / √(1 - β²))."""
    return math.exp(-math.pi * beta / math.sqrt(1.0 - beta * beta)) if beta > 0 else 1.0


def bond_report(cfg: SprayConfig) -> dict:
    """The bonds' closed-form figures and the capture margins (module docstring)."""
    table = scene_contact_table(cfg, "spray")
    ix = table.index
    r_min = 0.5 * (cfg.mortar_radius_mm[0] + cfg.mortar_radius_mm[1]) / 1e3
    rho_m, rho_a = cfg.mortar_density, cfg.aggregate_density
    m_mortar = rho_m * 4.0 / 3.0 * math.pi * r_min**3
    v = cfg.exit_speed_m_s
    bonds = {}
    for a, b in BONDING_PAIRS:
        bp = table.bond(ix(a), ix(b))
        if bp is None:
            continue
        rbar = bp.lam * r_min
        area = math.pi * rbar**2
        kn = bp.kn
        stretch = bp.rupture_stretch()
        fc = bp.ten * area
        gap = bp.max_gap * r_min if bp.max_gap > 0 else math.inf
        if gap < stretch:  # parted by the gap before its strength
            energy = 0.5 * kn * area * gap * gap
        elif bp.yields:
            energy = fc * (gap - 0.5 * stretch)
        else:
            energy = 0.5 * fc * stretch
        bonds[f"{a}-{b}"] = {
            "r_min_mm": 1e3 * r_min,
            "rbar_mm": 1e3 * rbar,
            "kn_pa_m": kn,
            "kn_area_n_m": kn * area,
            "tensile_strength_pa": bp.ten,
            "cohesion_pa": bp.coh,
            "rupture_stretch_mm": 1e3 * stretch,
            "rupture_stretch_over_rmin": stretch / r_min,
            "force_capacity_n": fc,
            "shear_capacity_n": bp.coh * area,
            "energy_capacity_j": energy,
            "yields": bp.yields,
            "mortar_period_ms": 1e3 * 2 * math.pi * math.sqrt(m_mortar / (kn * area)) if kn > 0 else math.inf,
            "max_gap_mm": 1e3 * gap if bp.max_gap > 0 else None,
            "forms": "on contact"
            if bp.form_on_contact
            else "at generation"
            if cfg.bond_formation == "generation"
            else "never",
        }
    particles = [("mortar ball", "mortar", m_mortar)] + [
        (f"{d:g} mm stone", "aggregate", rho_a * math.pi * (d / 1e3) ** 3 / 6.0) for d in STONES_MM
    ]
    captures = []
    for name, mat, m in particles:
        for surface, other in (("bare wall", "wall"), ("deposit", "mortar")):
            lin = table.pair(ix(mat), ix(other))
            e = restitution(lin.beta)
            ke_after = 0.5 * m * (e * v) ** 2
            key = next((f"{a}-{b}" for a, b in BONDING_PAIRS if {a, b} == {mat, other}), None)
            cap = bonds[key]["energy_capacity_j"] if key in bonds else 0.0
            captures.append(
                {
                    "particle": name,
                    "surface": surface,
                    "mass_kg": m,
                    "restitution": e,
                    "ke_impact_j": 0.5 * m * v * v,
                    "ke_after_j": ke_after,
                    "bond": key if key in bonds else None,
                    "capture_margin": cap / ke_after if ke_after > 0 else math.inf,
                }
            )
    return {
        "exit_speed_m_s": v,
        "bonds": bonds,
        "captures": captures,
        "settings": {
            k: getattr(cfg, k)
            for k in (
                "bond_strength_scale",
                "bond_rupture_stretch",
                "bond_max_gap",
                "bond_yield",
                "bond_formation",
                "stiffness_unit",
                "strength_unit",
                "itz_bond_scale",
                "cushion_wall_bond_scale",
            )
        },
    }


def bond_markdown(rep: dict) -> str:
    """The report as two tables."""
    L = [
        "| bond | R̄ mm | k̄n Ā N/m | rupture stretch mm (/ R_min) | F_c N | c̄ Ā N | E_c J | mortar period "
        "ms | forms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for k, b in rep["bonds"].items():
        L.append(
            f"| {k} | {b['rbar_mm']:.3g} | {b['kn_area_n_m']:.3g} | {b['rupture_stretch_mm']:.3g} "
            f"({b['rupture_stretch_over_rmin']:.3g}) | {b['force_capacity_n']:.3g} | "
            f"{b['shear_capacity_n']:.3g} | "
            f"{b['energy_capacity_j']:.3g} | {b['mortar_period_ms']:.3g} | {b['forms']}"
            f"{', yields until the gap' if b['yields'] else ''} |"
        )
    L += [
        "",
        f"Capture margin at {rep['exit_speed_m_s']:g} m/s: one bond's energy capacity over the kinetic "
        "energy "
        "kept after the impact (e: the surface's restitution).",
        "",
        "| particle | surface | KE at impact J | e | KE after J | bond | margin |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in rep["captures"]:
        L.append(
            f"| {c['particle']} | {c['surface']} | {c['ke_impact_j']:.3g} | {c['restitution']:.3g} | "
            f"{c['ke_after_j']:.3g} | {c['bond'] or 'none'} | {c['capture_margin']:.3g} |"
        )
    return "\n".join(L) + "\n"
