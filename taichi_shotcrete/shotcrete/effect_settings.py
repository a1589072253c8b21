"""How the scene applies the candidate effects of issue 7 (all off by default).

The settings are in :class:`~.settings.SprayConfig` (block "candidate effects (issue 7)");
the registry of them is :data:`taichi_shotcrete.calibration.candidates.CANDIDATES`.  Each function here is
the identity at the default settings, so a default run is the paper's model.

* Air jet (``air_jet_speed_m_s``, ``air_jet_core_B``, ``air_jet_spread``, ``air_drag_still``):
  an :class:`~taichi_shotcrete.effects.AirJet` from the nozzle outlet (x = 0, axis +x,
  D = 2 ``outlet_radius_mm``) is always in the force list, with u0 = 0 until launch, so
  switching it on never changes the compiled step.
* Rolling resistance (``rolling_friction``): mu_r of the CDT torque on every particle-particle
  and particle-wall pair (aggregate, mortar, wall), not on the nozzle (paste-lubricated steel).
* Cushion effect (``cushion_wall_bond_scale``, ``cushion_wall_damping_scale``): the target
  wall is bare, the deposit is fresh concrete.  The particle-particle contacts stand for
  "fresh concrete" and keep their Table 6 values; the wall pairs are scaled:
  mortar-wall pb_ten and pb_coh x ``cushion_wall_bond_scale``, aggregate-wall and
  mortar-wall normal and shear damping ratios x ``cushion_wall_damping_scale`` (capped at
  0.99).  So the wall / fresh-concrete ratio of each is multiplied by the scale.  For the
  linear spring-dashpot the normal restitution is e = exp(-pi beta / sqrt(1 - beta^2))
  (the textbook result; Schwager & Pöschel 2007, Granular Matter 9, 465, discuss when it
  holds), so a damping scale below 1 makes the bare wall bouncier.  The nozzle pairs are not scaled.
* Weak interfacial transition zone (``itz_bond_scale``): the paste next to an aggregate is
  more porous and weaker than the bulk paste (Scrivener, Crumbie & Laugesen 2004, Interface
  Science 12, 411-421), and Armelin & Banthia's rebound theory (1998) makes rebound mostly
  aggregate that the paste fails to hold.  The aggregate-mortar pb_ten and pb_coh are x
  ``itz_bond_scale``; the mortar-mortar and mortar-wall bonds keep their values.
* Bonds on impact only (``bond_zone_fraction`` f, off at 1): new bonds form only between
  particles within the last f of the spray distance D before the wall, x > D (1 - f); applied
  in ``scene.SprayScene._update_bondable`` (the engine's per-particle ``bondable`` gate), so
  the jet does not bond into a rope in flight.
* Contraction angle coupling (``angle_speed_coeff_per_deg``, ``angle_ref_deg``,
  ``angle_divergence_coeff``): at launch every particle gets the axial velocity
  ``exit_speed_m_s`` = speed_m_s (1 + k (angle - angle_ref)) and, with a divergence
  half-angle theta_d = k_div angle > 0, an added transverse velocity
  exit_speed tan(theta) (cos phi, sin phi) with the direction (theta, phi) uniform over the
  solid angle of the cone of half-angle theta_d: cos(theta) ~ U(cos theta_d, 1),
  phi ~ U(0, 2 pi), drawn from numpy's generator seeded with (seed, 7) (a stream of its own,
  so the mix is the same with and without divergence).  The axial component is the same for
  every particle, so the mean axial speed equals the formula exactly; the speed of a particle
  is exit_speed / cos(theta).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..effects import AirJet
from ..materials import MaterialTable
from .settings import SprayConfig

PARTICLE_MATERIALS = ("mortar", "aggregate")
DIVERGENCE_STREAM = 7  # numpy seed sequence (seed, 7) for the launch directions


def apply_candidate_contacts(table: MaterialTable, c: SprayConfig) -> None:
    """Rolling friction, the cushion scales and the ITZ scale on the contact table, in place (call after
    the nozzle pairs are copied from the wall pairs, so the nozzle is left as it is)."""
    if c.rolling_friction != 0.0:
        for a in PARTICLE_MATERIALS:
            for b in (*PARTICLE_MATERIALS, "wall"):
                i, j = table.index(a), table.index(b)
                if table.has_pair(i, j):
                    table.set_pair(a, b, rolling_friction=c.rolling_friction)
    w = table.index("wall")
    if c.cushion_wall_damping_scale != 1.0:
        s = c.cushion_wall_damping_scale
        for a in PARTICLE_MATERIALS:
            i = table.index(a)
            if table.has_pair(i, w):
                p = table.pair(i, w)
                table.set_pair(a, "wall", beta=min(0.99, p.beta * s), beta_s=min(0.99, p.beta_s * s))
    _scale_bond_strength(table, "mortar", "wall", c.cushion_wall_bond_scale)
    _scale_bond_strength(table, "aggregate", "mortar", c.itz_bond_scale)


def _scale_bond_strength(table: MaterialTable, a: str, b: str, s: float) -> None:
    """The a-b parallel bond's tensile strength and cohesion x ``s`` (nothing at 1 or without
    a bond)."""
    if s != 1.0:
        bp = table.bond(table.index(a), table.index(b))
        if bp is not None:
            table.set_bond(a, b, dataclasses.replace(bp, ten=bp.ten * s, coh=bp.coh * s))


def make_air_jet(c: SprayConfig) -> AirJet:
    """The scene's air jet, off (u0 = 0) until :func:`air_jet_on`."""
    return AirJet(
        u0=0.0,
        diameter=2 * c.outlet_radius_mm / 1e3,
        origin=(0.0, 0.0, 0.0),
        axis=(1.0, 0.0, 0.0),
        core_B=c.air_jet_core_B,
        spread=c.air_jet_spread,
        still_air=False,
    )


def air_jet_on(jet: AirJet, c: SprayConfig) -> None:
    """Switch the jet to the run's settings (at launch; no recompilation)."""
    jet.set(
        u0=c.air_jet_speed_m_s, still_air=c.air_drag_still, core_B=c.air_jet_core_B, spread=c.air_jet_spread
    )


def launch_velocities(c: SprayConfig, n: int, seed: int) -> np.ndarray:
    """The (n, 3) launch velocities [m/s] (module docstring: exit speed and divergence)."""
    v = np.zeros((n, 3))
    u = c.exit_speed_m_s
    v[:, 0] = u
    half = math.radians(c.divergence_half_angle_deg)
    if half > 0.0 and n > 0:
        rng = np.random.default_rng([int(seed), DIVERGENCE_STREAM])
        cos_t = 1.0 - rng.random(n) * (1.0 - math.cos(half))
        phi = 2.0 * math.pi * rng.random(n)
        tan_t = np.sqrt(1.0 - cos_t**2) / cos_t
        v[:, 1] = u * tan_t * np.cos(phi)
        v[:, 2] = u * tan_t * np.sin(phi)
    return v
