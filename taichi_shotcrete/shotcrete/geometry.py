"""The spraying scene's geometry, computed once: nozzle, outlet, target wall.

Along the jet axis +x (gravity -z, along the wall at a 90° spray angle):

* the inlet pipe of radius ``pipe_radius_mm`` from ``x_pipe`` (a back plate closes it) to
  ``x_cone``; its length holds the batch placed at ``place_solid_fraction`` plus 2 cm margins
  on each side, so it follows from the batch's solids volume;
* the converging cone from ``x_cone`` to the outlet at x = 0, radius ``pipe_radius_mm`` down to
  ``outlet_radius_mm``, of half angle ``contraction_angle_deg``: length
  (r_in - r_out) / tan(angle) (``SprayConfig.cone_length_m``);
* the target wall, a plane through ``wall_point`` = (``spray_distance_m``, 0, 0) with the unit
  normal ``wall_normal`` = (-sin a, 0, -cos a) towards the nozzle, a = ``spray_angle_deg``.

Everything that needs the wall's position or the nozzle's extent reads it here (the scene,
the measurement, the pictures, the writers' ``scene.json``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .settings import SprayConfig

MARGIN_M = 0.02  # free pipe length before and after the placed batch [m]
#: the nozzle's wall (pipe and cone, a shell: walls.py ``Cone.thickness``) [m]; a steel or rubber
#: wet-mix nozzle's wall is a few millimetres.  Inside, the pipe and cone are where they were;
#: outside, a ball that rebounded back past the outlet bounces off the nozzle.
NOZZLE_WALL_M = 0.005


@dataclass(frozen=True)
class SprayGeometry:
    """Positions [m] along the jet axis and the target wall (module docstring)."""

    r_in: float
    r_out: float
    cone_len: float
    place_length: float
    spray_distance: float
    spray_angle_deg: float

    @classmethod
    def of(cls, c: SprayConfig, solids_volume: float) -> SprayGeometry:
        """The geometry of a run whose batch has ``solids_volume`` [m^3] of particles."""
        r_in = c.pipe_radius_mm / 1e3
        return cls(
            r_in=r_in,
            r_out=c.outlet_radius_mm / 1e3,
            cone_len=c.cone_length_m,
            place_length=solids_volume / (c.place_solid_fraction * math.pi * r_in**2),
            spray_distance=c.spray_distance_m,
            spray_angle_deg=c.spray_angle_deg,
        )

    @property
    def x_cone(self) -> float:
        """Start of the cone (end of the pipe)."""
        return -self.cone_len

    @property
    def pipe_len(self) -> float:
        return self.place_length + 2 * MARGIN_M

    @property
    def x_pipe(self) -> float:
        """The pipe's back plate."""
        return self.x_cone - self.pipe_len

    @property
    def x_place(self) -> tuple[float, float]:
        """The stretch of the pipe the batch is placed in."""
        x0 = self.x_pipe + MARGIN_M
        return x0, x0 + self.place_length

    @property
    def wall_point(self) -> np.ndarray:
        return np.array([self.spray_distance, 0.0, 0.0])

    @property
    def wall_normal(self) -> np.ndarray:
        a = math.radians(self.spray_angle_deg)
        return np.array([-math.sin(a), 0.0, -math.cos(a)])

    def wall_distance(self, x: np.ndarray) -> np.ndarray:
        """Signed distance of points (k, 3) to the wall plane [m], positive on the nozzle's side."""
        return (x - self.wall_point) @ self.wall_normal

    def info(self) -> dict:
        """The geometry as the writers' ``scene.json`` holds it."""
        return {
            "x_pipe_m": float(self.x_pipe),
            "x_cone_m": float(self.x_cone),
            "spray_distance_m": float(self.spray_distance),
            "wall_point_m": [float(a) for a in self.wall_point],
            "wall_normal": [float(a) for a in self.wall_normal],
            "pipe_radius_m": self.r_in,
            "outlet_radius_m": self.r_out,
        }
