"""Wall geometry: infinite planes and converging cones (the nozzle's contraction).

Geometry is separate from the force walls exert: a wall only answers "how far is this point
from my surface, and in which direction".  The same contact law as between particles is then
applied (``contact/linear.py``), with the wall as piece B of zero velocity (or the plane's
translation velocity) and infinite mass, so m_c = m_ball.

* :class:`Plane`: point p0 and unit normal n pointing to the side where particles live.
  Signed distance s = (x - p0) . n.  One-sided: a particle that has crossed it is pushed back.
  With ``radius`` > 0 the plane is a disc of that radius about p0 (a pipe's end plate): a
  centre whose foot on the plane lies farther from p0 is not in contact.
* :class:`Cone`: the inside of a truncated cone (frustum) along a unit axis e from ``apex``
  point a (s = 0, radius r0) to s = length (radius r1); r0 = r1 is a pipe.  Particles live
  inside; the contact point is the closest point of the generator segment in the (s, rho)
  half plane, so the rim edges at both ends are contacts too.  A converging nozzle has
  r1 < r0, and its *half* angle is atan((r0 - r1) / length).  With ``thickness`` t > 0 the
  cone is a solid shell instead: the points within t/2 of the generator moved out by t/2
  along its outward normal, so the inner face stays where it was, the outer face lies t
  farther out and the rims are rounded; it acts from both sides (a ball outside bounces off
  its outer face).

Reach: a centre more than its own radius behind a surface (one-sided plane or cone) is not
in contact (``contact/pairs.py``): a one-sided surface pushes back what has just crossed it,
it does not pull a particle in from afar (until 2026-12-24 it did, with a force k_n times the
distance: a ball flying back past a nozzle was shot into it at km/s).
"""

import math
from dataclasses import dataclass

import numpy as np
import taichi as ti

from .errors import SettingError

PLANE = 0
CONE = 1
FAR = 1.0e30  # surface() distance of a point a wall does not reach [m]


def _unit(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(3)
    n = float(np.linalg.norm(a))
    if not (n > 0 and math.isfinite(n)):
        raise SettingError(name, tuple(a), "a non-zero finite 3-vector")
    return a / n


@dataclass
class Plane:
    """An infinite plane wall.

    Attributes:
        point: a point of the plane [m].
        normal: normal pointing towards the particles' side (normalised here).
        material: wall material name.
        velocity: translation velocity [m/s] (the plane moves with it).
        display_size: edge of the square drawn for output [m].
        radius: > 0: the plane is a disc of this radius about ``point`` [m]; 0: infinite.
    """

    point: tuple = (0.0, 0.0, 0.0)
    normal: tuple = (0.0, 0.0, 1.0)
    material: str = "wall"
    velocity: tuple = (0.0, 0.0, 0.0)
    display_size: float = 1.0
    radius: float = 0.0

    def __post_init__(self) -> None:
        self.normal = tuple(_unit(self.normal, "plane.normal"))
        if not (self.radius >= 0 and math.isfinite(self.radius)):
            raise SettingError("plane.radius", self.radius, "a finite value >= 0 [m] (0: infinite)")

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """A square of ``display_size`` as (points (4, 3), triangles (2, 3))."""
        n = np.asarray(self.normal)
        t1 = np.cross(n, [1.0, 0.0, 0.0])
        if np.linalg.norm(t1) < 1e-6:
            t1 = np.cross(n, [0.0, 1.0, 0.0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        h = 0.5 * self.display_size
        p = np.asarray(self.point)
        pts = np.array([p + h * (a * t1 + b * t2) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        return pts, np.array([[0, 1, 2], [0, 2, 3]])


@dataclass
class Cone:
    """The inside of a truncated cone, or a pipe when r0 == r1.

    Attributes:
        apex: point on the axis where the radius is ``r0`` [m] (s = 0).
        axis: axis direction, from the r0 end to the r1 end (normalised here).
        r0: radius at s = 0 [m].
        r1: radius at s = length [m].
        length: axial length [m].
        material: wall material name.
        thickness: > 0: a two-sided solid shell of this thickness outside the inner face [m]
            (module docstring); 0: the one-sided inner surface.
    """

    apex: tuple = (0.0, 0.0, 0.0)
    axis: tuple = (1.0, 0.0, 0.0)
    r0: float = 0.0325
    r1: float = 0.025
    length: float = 0.05
    material: str = "wall"
    thickness: float = 0.0

    def __post_init__(self) -> None:
        self.axis = tuple(_unit(self.axis, "cone.axis"))
        for k in ("r0", "r1", "length"):
            v = getattr(self, k)
            if not (v > 0 and math.isfinite(v)):
                raise SettingError(f"cone.{k}", v, "a finite value > 0 [m]")
        if not (self.thickness >= 0 and math.isfinite(self.thickness)):
            raise SettingError("cone.thickness", self.thickness, "a finite value >= 0 [m] (0: one-sided)")

    @property
    def half_angle_deg(self) -> float:
        """Half angle of the cone [deg]: atan((r0 - r1) / length)."""
        return math.degrees(math.atan((self.r0 - self.r1) / self.length))

    def mesh(self, segments: int = 48) -> tuple[np.ndarray, np.ndarray]:
        """The lateral surface as (points, triangles)."""
        e = np.asarray(self.axis)
        t1 = np.cross(e, [0.0, 0.0, 1.0])
        if np.linalg.norm(t1) < 1e-6:
            t1 = np.cross(e, [0.0, 1.0, 0.0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(e, t1)
        a = np.asarray(self.apex)
        ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
        ring = np.cos(ang)[:, None] * t1 + np.sin(ang)[:, None] * t2
        pts = np.vstack([a + self.r0 * ring, a + self.length * e + self.r1 * ring])
        tri = []
        for k in range(segments):
            k1 = (k + 1) % segments
            tri += [[k, k1, segments + k], [k1, segments + k1, segments + k]]
        return pts, np.array(tri)


@ti.data_oriented
class WallSet:
    """Taichi storage of up to ``capacity`` walls (geometry as run-time values)."""

    def __init__(self, capacity: int, real) -> None:
        if capacity < 0:
            raise SettingError("max_walls", capacity, "an integer >= 0")
        self.capacity = capacity
        c = max(capacity, 1)
        self.kind = ti.field(ti.i32, c)
        self.mat = ti.field(ti.i32, c)
        self.p = ti.Vector.field(3, real, c)  # plane point / cone apex
        self.n = ti.Vector.field(3, real, c)  # plane normal / cone axis
        self.vel = ti.Vector.field(3, real, c)
        self.r0 = ti.field(real, c)
        self.r1 = ti.field(real, c)
        self.length = ti.field(real, c)
        self.thick = ti.field(real, c)  # cone: shell thickness (0: one-sided)
        # cone: the shell's mid generator's offset from the inner one, (s, rho) [m] (add())
        self.off_s = ti.field(real, c)
        self.off_r = ti.field(real, c)
        self.disc = ti.field(real, c)  # plane: disc radius (0: infinite)
        self.count = ti.field(ti.i32, ())
        self.walls: list = []

    def add(self, wall, mat_index: int) -> int:
        k = len(self.walls)
        if k >= self.capacity:
            raise SettingError("max_walls", self.capacity, f"at least {k + 1} to add another wall")
        self.mat[k] = mat_index
        if isinstance(wall, Plane):
            self.kind[k] = PLANE
            self.p[k] = wall.point
            self.n[k] = wall.normal
            self.vel[k] = wall.velocity
            self.disc[k] = wall.radius
            self.thick[k] = 0.0
            self.off_s[k] = 0.0
            self.off_r[k] = 0.0
        elif isinstance(wall, Cone):
            self.kind[k] = CONE
            self.p[k] = wall.apex
            self.n[k] = wall.axis
            self.vel[k] = (0.0, 0.0, 0.0)
            self.r0[k] = wall.r0
            self.r1[k] = wall.r1
            self.length[k] = wall.length
            self.thick[k] = wall.thickness
            # half the thickness along the generator's outward normal (-dr, ds) / L
            dr, half = wall.r1 - wall.r0, 0.5 * wall.thickness
            g_len = math.hypot(wall.length, dr)
            self.off_s[k] = -dr / g_len * half
            self.off_r[k] = wall.length / g_len * half
            self.disc[k] = 0.0
        else:
            raise SettingError("wall", type(wall).__name__, "a Plane or a Cone")
        self.walls.append(wall)
        self.count[None] = k + 1
        return k

    def clear(self) -> None:
        self.walls = []
        self.count[None] = 0

    @ti.func
    def surface(self, w, x):
        """Signed distance from x to wall w's surface (positive on the particles' side),
        the unit normal from x towards the wall, and the closest surface point."""
        sd = 0.0
        nrm = ti.Vector([0.0, 0.0, 1.0])
        q = x
        if self.kind[w] == PLANE:  # PLANE: cheap; callers may pre-test out_of_reach()
            pn = self.n[w]
            rel = x - self.p[w]
            sd = rel.dot(pn)
            nrm = -pn
            q = x - sd * pn
            if self.disc[w] > 0.0 and rel.norm_sqr() - sd * sd > self.disc[w] ** 2:
                sd = FAR  # beside the disc: no contact
        else:
            e = self.n[w]
            rel = x - self.p[w]
            s = rel.dot(e)
            radial = rel - s * e
            rho = radial.norm()
            rhat = ti.Vector([0.0, 0.0, 0.0])
            if rho > 0.0:
                rhat = radial / rho
            else:
                # on the axis: any radial direction will do
                t = e.cross(ti.Vector([0.0, 0.0, 1.0]))
                if t.norm() < 1e-6:
                    t = e.cross(ti.Vector([0.0, 1.0, 0.0]))
                rhat = t.normalized()
            r0 = self.r0[w]
            r1 = self.r1[w]
            ln = self.length[w]
            ds = ln
            dr = r1 - r0
            half = 0.5 * self.thick[w]
            # the generator segment (0, r0)-(ln, r1) in the (s, rho) plane; a shell's mid
            # surface is moved out by half its thickness along the outward normal (off_s, off_r)
            s0 = self.off_s[w]
            q0 = r0 + self.off_r[w]
            t_par = ((s - s0) * ds + (rho - q0) * dr) / (ds * ds + dr * dr)
            t_par = ti.min(ti.max(t_par, 0.0), 1.0)
            qs = s0 + t_par * ds
            qr = q0 + t_par * dr
            q = self.p[w] + qs * e + qr * rhat
            dist = ti.sqrt((s - qs) ** 2 + (rho - qr) ** 2)
            if dist > 0.0:
                nrm = (q - x) / dist
            else:
                nrm = rhat
            if half > 0.0:
                # two-sided shell: the distance to its faces, the contact point on the face
                sd = dist - half
                q = q - half * nrm
            else:
                # One-sided lateral surface: a centre that crossed it between the two ends is
                # pushed back inside; beyond the ends only the rim edges act, from any side.
                r_here = r0 + ti.min(ti.max(s / ln, 0.0), 1.0) * dr
                inside = (s < 0.0) or (s > ln) or (rho <= r_here)
                sd = dist
                if not inside:
                    sd = -dist
                    nrm = -nrm
        return sd, nrm, q

    @ti.func
    def reaches(self, sd, r):
        """Whether a ball of radius r whose centre lies at ``surface``'s distance sd is in
        contact: it overlaps (sd < r) and its centre is at most r behind the surface (the
        reach, module docstring)."""
        return sd < r and sd > -r

    @ti.func
    def out_of_reach(self, w, x, r):
        """A cheap test before :meth:`surface`: True when a ball of radius r at x cannot touch
        wall w, being r or more in front of a plane, or beyond a cone's ends along its axis by
        more than r and half its thickness (the closest surface point lies between the ends,
        so the distance to it is at least that far)."""
        s = (x - self.p[w]).dot(self.n[w])
        far = False
        if self.kind[w] == PLANE:
            far = s >= r
        else:
            s0 = self.off_s[w]
            m = (r + 0.5 * self.thick[w]) * (1.0 + 1e-9)
            far = s < s0 - m or s > s0 + self.length[w] + m
        return far

    @ti.func
    def translate(self, w, dt):
        """Move plane w by its velocity over dt (cones are fixed)."""
        if self.kind[w] == PLANE:
            self.p[w] += self.vel[w] * dt
