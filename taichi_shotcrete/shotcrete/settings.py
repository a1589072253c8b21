"""Settings of the shotcrete spraying scene, with presets and ``key=value`` overrides.

Every setting has a unit and an allowed range; a bad value raises a
:class:`~taichi_shotcrete.errors.SettingError` naming it, before any work starts.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields

from ..errors import SettingError
from ..materials import did_you_mean


@dataclass(frozen=True)
class SprayConfig:
    """One spraying run.  SI units unless the name says otherwise.

    Geometry (PHYSICS.md §4; the paper gives no nozzle dimensions, so these are documented
    defaults): an inlet pipe of radius ``pipe_radius_mm`` and length ``pipe_length_m`` feeds a
    converging cone down to ``outlet_radius_mm``; the cone's *half* angle is
    ``contraction_angle_deg`` (the paper's "contraction angle" read as the half angle), so its
    length is (r_in - r_out) / tan(angle).  The nozzle outlet is at x = 0, the jet runs along
    +x, the target wall is at x = ``spray_distance_m`` and gravity is -z, along the wall.
    """

    # design factors (the paper's Table 3 columns)
    aggregate_mm: str = "15"  # a single size ("15") or a class ("5-11"), see aggregate_size_is
    spray_distance_m: float = 1.0
    contraction_angle_deg: float = 6.0
    spray_angle_deg: float = 90.0  # angle between the jet axis and the wall
    speed_m_s: float = 20.0
    # mix (section 3.2, Table 4)
    aggregate_size_is: str = "diameter"  # or "radius"
    mortar_radius_mm: tuple = (2.0, 3.0)
    mortar_fraction: float = 0.4  # of the solids' volume
    porosity: float = 0.2
    mortar_density: float = 1500.0
    aggregate_density: float = 2500.0
    local_damping: float = 0.7  # Table 4; used while the mix relaxes
    spray_local_damping: float = 0.0  # once the jet is launched (PHYSICS.md §3)
    rest_local_damping: float = 0.0  # > 0: all particles from settle_s after the arrival on (scene.py; 0.7 = Table 4)
    deposit_local_damping: float = 0.7  # the deposit's (stuck) particles only (scene.py _damp_deposit;
    # Table 4's 0.7, where PFC's local damping is Galilean-valid: at rest on the wall); 0: off
    deposit_damping_delay_s: float = 0.002  # ... once stuck at every check for this long (a bounce is not)
    deposit_layer_m: float = 0.1  # ... and within this distance of the wall (a rope reaching out is not)
    relax_cycles: int = 2000
    relax_zero_every: int = 25  # paper: 5 (at PFC's time step; at ours 5 converges far slower)
    relax_max_overlap: float = 0.05  # of the smaller radius; relaxation goes on until below
    # nozzle and batch
    pipe_radius_mm: float = 32.5
    outlet_radius_mm: float = 25.0
    batch_length_m: float = 0.10
    place_solid_fraction: float = 0.5  # solids' share of the pipe length the balls are placed in
    bond_in_nozzle: bool = False  # bonds form only after the outlet unless true
    # contact table: paper Table 6, and how to read its unit-less numbers
    stiffness_unit: str = "kN/m"
    strength_unit: str = "Pa"
    # run control
    settle_s: float = 0.05
    rest_speed_m_s: float = 0.5  # deposit's mass-weighted median speed at rest below this
    rest_com_speed_m_s: float = 0.05  # ... and its centre of mass slower than this (no sliding)
    late_speed_m_s: float = 5.0  # in-flight particles slower than this are not waited for (measure.py)
    late_max_fraction: float = 0.05  # ... while their mass is at most this share of the batch
    max_time_s: float = 1.0
    dt_safety: float = 0.5
    # measurement
    range_mass_fraction: float = 0.95
    # calibration scales (issue 6): multipliers on the Table 6 values, 1 = as published
    bond_strength_scale: float = 1.0  # x every parallel-bond tensile strength and cohesion
    friction_scale: float = 1.0  # x every friction coefficient (particle-particle and -wall)
    damping_scale: float = 1.0  # x every critical damping ratio (capped at 0.99)
    # candidate effects (issue 7), all off by default (PHYSICS.md §5; effect_settings.py says
    # how each is applied, effects/candidates.py lists them for residual analysis)
    air_jet_speed_m_s: float = 0.0  # carrier air exit speed u0 [m/s]; 0: no air jet
    air_jet_core_B: float = 5.8  # decay constant B of u_c = u0 B D / x (Pope 2000, §5.1)
    air_jet_spread: float = 0.094  # spreading rate S of r_1/2 = S x (Pope 2000, §5.1)
    air_drag_still: bool = False  # with no air jet, drag against still air
    rolling_friction: float = 0.0  # CDT rolling resistance mu_r, particle-particle and -wall pairs
    cushion_wall_bond_scale: float = 1.0  # x mortar-wall bond strengths (bare wall vs fresh layer)
    itz_bond_scale: float = 1.0  # x aggregate-mortar bond strengths (weak interfacial transition zone)
    bond_zone_fraction: float = 1.0  # bonds form only in this last share of the spray distance (1: anywhere past the outlet)
    cushion_wall_damping_scale: float = 1.0  # x particle-wall damping ratios (capped at 0.99)
    angle_speed_coeff_per_deg: float = 0.0  # exit speed = speed_m_s (1 + k (angle - angle_ref_deg))
    angle_ref_deg: float = 6.0  # contraction angle at which the exit speed is speed_m_s
    angle_divergence_coeff: float = 0.0  # divergence half angle = coeff x contraction angle

    # ----------------------------------------------------------------- derived
    @property
    def exit_speed_m_s(self) -> float:
        """Axial launch speed [m/s]: speed_m_s (1 + k (contraction angle - angle_ref_deg))."""
        return self.speed_m_s * (1.0 + self.angle_speed_coeff_per_deg
                                 * (self.contraction_angle_deg - self.angle_ref_deg))

    @property
    def divergence_half_angle_deg(self) -> float:
        """Half angle [deg] of the launch directions' cone: coeff x contraction angle."""
        return self.angle_divergence_coeff * self.contraction_angle_deg

    @property
    def aggregate_range_mm(self) -> tuple[float, float]:
        """(min, max) aggregate *diameter* [mm]."""
        a, b = parse_size(self.aggregate_mm)
        if self.aggregate_size_is == "radius":
            a, b = 2 * a, 2 * b
        return a, b

    @property
    def cone_length_m(self) -> float:
        r_in, r_out = self.pipe_radius_mm / 1e3, self.outlet_radius_mm / 1e3
        return (r_in - r_out) / math.tan(math.radians(self.contraction_angle_deg))

    def validate(self) -> "SprayConfig":
        def rng(name, lo, hi, unit=""):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and lo <= v <= hi):
                raise SettingError(name, v, f"{lo} .. {hi} {unit}".strip())

        a, b = parse_size(self.aggregate_mm)
        if self.aggregate_size_is not in ("diameter", "radius"):
            raise SettingError("aggregate_size_is", self.aggregate_size_is, "diameter or radius")
        lo, hi = self.aggregate_range_mm
        if not (2.0 <= lo <= hi <= 50.0):
            raise SettingError("aggregate_mm", self.aggregate_mm, "aggregate diameters within 2 .. 50 mm")
        rng("spray_distance_m", 0.1, 3.0, "m")
        rng("contraction_angle_deg", 1.0, 30.0, "deg (half angle)")
        rng("spray_angle_deg", 30.0, 90.0, "deg")
        rng("speed_m_s", 1.0, 100.0, "m/s")
        m0, m1 = self.mortar_radius_mm
        if not (0.5 <= m0 <= m1 <= 10.0):
            raise SettingError("mortar_radius_mm", self.mortar_radius_mm, "0.5 <= min <= max <= 10 mm")
        rng("mortar_fraction", 0.0, 1.0)
        rng("porosity", 0.0, 0.6)
        rng("mortar_density", 100.0, 10000.0, "kg/m^3")
        rng("aggregate_density", 100.0, 10000.0, "kg/m^3")
        rng("local_damping", 0.0, 0.99)
        rng("spray_local_damping", 0.0, 0.99)
        rng("rest_local_damping", 0.0, 0.99)
        rng("deposit_local_damping", 0.0, 0.99)
        rng("deposit_damping_delay_s", 0.0, 0.1)
        rng("deposit_layer_m", 0.001, 10.0, "m")
        rng("relax_cycles", 0, 100000, "cycles")
        rng("relax_zero_every", 1, 1000, "cycles")
        rng("relax_max_overlap", 0.001, 1.0, "(overlap / smaller radius)")
        rng("outlet_radius_mm", 5.0, 100.0, "mm")
        if not (self.outlet_radius_mm < self.pipe_radius_mm <= 200.0):
            raise SettingError("pipe_radius_mm", self.pipe_radius_mm, f"> outlet_radius_mm = {self.outlet_radius_mm} and <= 200 mm")
        if 2 * hi / 1e3 > self.outlet_radius_mm * 2 / 1e3:
            raise SettingError("aggregate_mm", self.aggregate_mm, f"aggregate smaller than the {2 * self.outlet_radius_mm} mm outlet")
        rng("batch_length_m", 0.005, 2.0, "m")
        rng("place_solid_fraction", 0.1, 0.8)
        rng("settle_s", 0.0, 5.0, "s")
        rng("rest_speed_m_s", 0.0, 10.0, "m/s")
        rng("rest_com_speed_m_s", 0.0, 10.0, "m/s")
        rng("late_speed_m_s", 0.0, 100.0, "m/s (0: wait for every particle in flight)")
        rng("late_max_fraction", 0.0, 1.0, "(of the batch mass; 0: wait for every particle in flight)")
        rng("max_time_s", 0.01, 100.0, "s")
        rng("dt_safety", 0.01, 1.0)
        rng("range_mass_fraction", 0.5, 1.0)
        rng("bond_strength_scale", 1e-3, 1e6, "(x Table 6 strengths)")
        rng("friction_scale", 0.0, 10.0, "(x Table 6 friction)")
        rng("damping_scale", 0.0, 1.98, "(x Table 6 damping ratios; 0.5 x 1.98 = 0.99)")
        # candidate effects (issue 7)
        rng("air_jet_speed_m_s", 0.0, 300.0, "m/s (0: no air jet)")
        rng("air_jet_core_B", 3.0, 10.0, "(Pope 2000: 5.8)")
        rng("air_jet_spread", 0.05, 0.2, "(r_1/2 per distance; Pope 2000: 0.094)")
        if not isinstance(self.air_drag_still, bool):
            raise SettingError("air_drag_still", self.air_drag_still, "true or false")
        rng("rolling_friction", 0.0, 1.0, "(rolling resistance mu_r)")
        rng("cushion_wall_bond_scale", 0.0, 100.0, "(x Table 6 mortar-wall bond strengths)")
        rng("itz_bond_scale", 0.0, 100.0, "(x Table 6 aggregate-mortar bond strengths)")
        rng("bond_zone_fraction", 0.01, 1.0, "(share of the spray distance before the wall where bonds may form; 1 = anywhere past the outlet)")
        rng("cushion_wall_damping_scale", 0.0, 1.98, "(x Table 6 particle-wall damping; 0.5 x 1.98 = 0.99)")
        rng("angle_speed_coeff_per_deg", -0.2, 0.2, "per deg")
        rng("angle_ref_deg", 1.0, 30.0, "deg")
        rng("angle_divergence_coeff", 0.0, 3.0, "(divergence half angle / contraction angle)")
        if not (1.0 <= self.exit_speed_m_s <= 100.0):
            raise SettingError("angle_speed_coeff_per_deg", self.angle_speed_coeff_per_deg,
                               "a value giving an exit speed within 1 .. 100 m/s",
                               f"gives {self.exit_speed_m_s:.4g} m/s at {self.contraction_angle_deg} deg")
        if not (self.divergence_half_angle_deg <= 45.0):
            raise SettingError("angle_divergence_coeff", self.angle_divergence_coeff,
                               "a value giving a divergence half angle <= 45 deg",
                               f"gives {self.divergence_half_angle_deg:.4g} deg")
        from ..config import STIFFNESS_UNITS, STRENGTH_UNITS

        if self.stiffness_unit not in STIFFNESS_UNITS:
            raise SettingError("stiffness_unit", self.stiffness_unit, " or ".join(STIFFNESS_UNITS))
        if self.strength_unit not in STRENGTH_UNITS:
            raise SettingError("strength_unit", self.strength_unit, " or ".join(STRENGTH_UNITS))
        return self

    def with_settings(self, pairs: dict) -> "SprayConfig":
        """A copy with settings changed from strings or values (``--set key=value``)."""
        names = {f.name: f for f in fields(self)}
        changes = {}
        for key, raw in pairs.items():
            if key not in names:
                raise SettingError(key, raw, "a scene setting: " + ", ".join(names), did_you_mean(key, names))
            current = getattr(self, key)
            changes[key] = _coerce(key, raw, current)
        return dataclasses.replace(self, **changes).validate()

    @classmethod
    def from_dict(cls, d: dict) -> "SprayConfig":
        """The settings of an ``as_dict`` (a stored run's, a ``settings.json``): the derived
        keys it also holds are skipped, lists become tuples where the setting is one."""
        names = {f.name: f for f in fields(cls)}
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items() if k in names})

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["mortar_radius_mm"] = list(self.mortar_radius_mm)
        d["cone_length_m"] = self.cone_length_m
        d["aggregate_diameter_range_mm"] = list(self.aggregate_range_mm)
        return d


def parse_size(text) -> tuple[float, float]:
    """'15' -> (15, 15); '5-11' -> (5, 11)."""
    s = str(text).replace("~", "-").strip()
    try:
        parts = [float(p) for p in s.split("-")] if "-" in s[1:] else [float(s)]
    except ValueError:
        raise SettingError("aggregate_mm", text, "a size such as 15 or a class such as 5-11 [mm]") from None
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2 or not (0 < parts[0] <= parts[1]):
        raise SettingError("aggregate_mm", text, "a size such as 15 or a class such as 5-11 [mm]")
    return parts[0], parts[1]


def _coerce(key: str, raw, current):
    if not isinstance(raw, str):
        return raw
    try:
        if isinstance(current, bool):
            if raw.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return raw.lower() in ("true", "1")
        if isinstance(current, int):
            return int(raw)
        if isinstance(current, float):
            return float(raw)
        if isinstance(current, tuple):
            return tuple(float(p) for p in raw.split(","))
    except ValueError:
        raise SettingError(key, raw, f"a value of the type of its default ({current!r})") from None
    return raw


PRESETS = {
    # what results are quoted at
    "default": {},
    # small batch for tests and first tries: the 8 quick field groups x 2 seeds in minutes
    "quick": {"batch_length_m": 0.025, "relax_cycles": 1500, "settle_s": 0.02, "dt_safety": 0.5,
              "max_time_s": 0.5},
}


def preset(name: str) -> SprayConfig:
    if name not in PRESETS:
        raise SettingError("preset", name, " or ".join(PRESETS), did_you_mean(name, PRESETS))
    return SprayConfig().with_settings(PRESETS[name])
