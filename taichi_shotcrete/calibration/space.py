"""Calibration spaces: which scene settings a calibration fits, with their prior ranges.

``scales`` (the default, :data:`.surrogate.DEFAULT_PARAMS`) is the old two-factor space: every bond
strength and every friction coefficient of Table 6 times one factor each.  Two factors cannot fit
the field (issue 25: rebound 0.0-2.8 % against 9.1-15.3 % at the default preset), and the friction
factor reaches the nozzle too.

``physical`` (issue 25, item 1) fits the paste's and the stones' own properties, each a setting
with a unit and a prior range from the literature as ``../shared/MODEL-AUDIT.md`` section 3 reads
it; the nozzle's friction is none of them (``nozzle_friction``, not scaled).  Table 6's strengths
are read in Pa (``strength_unit``), so the paste bond's tensile strength is 60 kPa times
``bond_strength_scale``, the aggregate-paste (ITZ) and paste-wall bonds a tenth of that times
``itz_bond_scale`` and ``cushion_wall_bond_scale``.  ``shotcrete calibrate --space physical``
fits them all; ``--param NAME=LO:HI`` narrows or replaces any of them.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import SettingError
from .surrogate import DEFAULT_PARAMS, Param

TABLE6_PASTE_TENSILE_PA = 6e4  # mortar-mortar pb_ten of Table 6, read in Pa


@dataclass(frozen=True)
class Prior:
    """One fitted setting: its search range (``param``), the unit of the physical quantity it
    sets, that quantity's range and why."""

    param: Param
    unit: str
    quantity: str
    reason: str


PHYSICAL = (
    Prior(
        Param("bond_strength_scale", 0.3e3 / TABLE6_PASTE_TENSILE_PA, 100e3 / TABLE6_PASTE_TENSILE_PA, True),
        "x Table 6 (60 kPa)",
        "paste bond tensile strength 0.3-100 kPa",
        "wet-mix yield stress is about 0.1-2 kPa and a coarse-grained bond needs 3-10 times the "
        "continuum value; holding a 100 mm layer on a wall takes about 2 kPa at the interface "
        "(not the 2.3 MPa of the old two-factor fit, a hardened concrete's tensile strength)",
    ),
    Prior(
        Param("bond_rupture_stretch", 0.05, 1.0, True),
        "mean mortar radius",
        "stretch at which a paste bond breaks, 0.05-1 R",
        "paste and liquid bridges rupture at separations of order 0.1-0.5 R; Table 6 at x 37.7 "
        "implied 45-90 R",
    ),
    Prior(
        Param("itz_bond_scale", 1.0, 10.0, True),
        "x Table 6's aggregate-paste bond (0.1 of the paste's)",
        "ITZ over paste strength 0.1-1",
        "the interfacial transition zone around a stone is weaker than the paste, up to as strong",
    ),
    Prior(
        Param("cushion_wall_bond_scale", 0.5, 10.0, True),
        "x Table 6's paste-wall bond (0.1 of the paste's)",
        "bare-wall adhesion over paste strength 0.05-1",
        "the first layer's adhesion to the substrate, from a weak fraction of the paste's to all of it",
    ),
    Prior(
        Param("paste_damping_ratio", 0.5, 0.95, False),
        "critical damping ratio",
        "restitution of a paste contact 0.16-0.0006",
        "fresh mortar lumps barely bounce; Table 6's 0.5 is the elastic end",
    ),
    Prior(
        Param("aggregate_wall_damping_ratio", 0.1, 0.5, False),
        "critical damping ratio",
        "restitution of a stone on the bare wall 0.73-0.16",
        "rock on steel or concrete 0.5-0.8 dry, lower with a paste film; Table 6's 0.3 gives 0.37",
    ),
    Prior(
        Param("paste_friction", 0.05, 0.4, False),
        "friction coefficient",
        "friction of every contact with paste 0.05-0.4",
        "a paste film lubricates; Table 6 has 0.1-0.2",
    ),
    Prior(
        Param("aggregate_friction", 0.2, 0.6, False),
        "friction coefficient",
        "friction of stone on stone and on the wall 0.2-0.6",
        "rock on rock or steel with a paste film; Table 6 has 0.3",
    ),
)

SPACES = ("scales", "physical")


def space_params(name: str) -> list[Param]:
    """The parameters of calibration space ``name`` (module docstring)."""
    if name == "scales":
        return list(DEFAULT_PARAMS)
    if name == "physical":
        return [p.param for p in PHYSICAL]
    raise SettingError("--space", name, " or ".join(SPACES))


def space_markdown() -> list[str]:
    """The physical space as a table (docs and a calibration's report)."""
    L = [
        "| setting | search range | unit | quantity | why |",
        "|---|---|---|---|---|",
    ]
    for p in PHYSICAL:
        q = p.param
        rng = f"{q.lo:.3g} .. {q.hi:.3g} ({'log' if q.log else 'linear'})"
        L.append(f"| `{q.name}` | {rng} | {p.unit} | {p.quantity} | {p.reason} |")
    return L


__all__ = ["PHYSICAL", "SPACES", "Prior", "space_markdown", "space_params"]
