"""Verification cases: each runs a small simulation and compares with a closed form.

``shotcrete verify`` prints them; the tests call the same functions.  Every case returns a
:class:`CaseResult` with the measured value, the closed-form value, the relative error
(absolute where the expected value is 0, as for conservation errors), the tolerance and
pass/fail.
"""

from __future__ import annotations

from collections.abc import Callable

from .bond_yield import case_bond_yield_shear, case_bond_yield_tension
from .bonds import (
    case_bond_bend,
    case_bond_contact,
    case_bond_freq,
    case_bond_impact_rule,
    case_bond_max_gap,
    case_bond_shear,
    case_bond_shear_compressed,
    case_bond_stretch,
    case_bond_tension,
    case_bond_twist,
    case_bond_wall,
)
from .common import CaseResult, duration_closed_form, restitution_closed_form
from .contact import (
    case_cone_inside,
    case_coulomb,
    case_duration_pp,
    case_duration_wall,
    case_energy,
    case_momentum,
    case_plane_tilted,
    case_plastic_pp,
    case_plastic_wall,
    case_restitution_pp,
    case_restitution_wall,
    case_rolling,
)
from .grid import case_grid_mono, case_grid_poly12

#: every case by name, in the order ``shotcrete verify`` runs them
CASES: dict[str, Callable[[], CaseResult]] = {
    "grid_mono": case_grid_mono,
    "grid_poly12": case_grid_poly12,
    "restitution_pp": case_restitution_pp,
    "duration_pp": case_duration_pp,
    "restitution_wall": case_restitution_wall,
    "duration_wall": case_duration_wall,
    "plastic_pp": case_plastic_pp,
    "plastic_wall": case_plastic_wall,
    "plane_tilted": case_plane_tilted,
    "cone_inside": case_cone_inside,
    "momentum": case_momentum,
    "energy": case_energy,
    "rolling": case_rolling,
    "coulomb": case_coulomb,
    "bond_tension": case_bond_tension,
    "bond_shear": case_bond_shear,
    "bond_shear_compressed": case_bond_shear_compressed,
    "bond_bend": case_bond_bend,
    "bond_twist": case_bond_twist,
    "bond_freq": case_bond_freq,
    "bond_wall": case_bond_wall,
    "bond_contact": case_bond_contact,
    "bond_stretch": case_bond_stretch,
    "bond_max_gap": case_bond_max_gap,
    "bond_impact_rule": case_bond_impact_rule,
    "bond_yield_tension": case_bond_yield_tension,
    "bond_yield_shear": case_bond_yield_shear,
}


def check_names(names: list[str] | None) -> list[str]:
    """The case names to run (all by default); an unknown one raises, naming the known ones."""
    from ..errors import SettingError
    from ..materials import did_you_mean

    names = names or list(CASES)
    for n in names:
        if n not in CASES:
            raise SettingError("verify case", n, f"one of {', '.join(CASES)}", did_you_mean(n, CASES))
    return names


def run_cases(names: list[str] | None = None) -> list[CaseResult]:
    return [CASES[n]() for n in check_names(names)]


__all__ = [
    "CASES",
    "CaseResult",
    "check_names",
    "duration_closed_form",
    "restitution_closed_form",
    "run_cases",
]
