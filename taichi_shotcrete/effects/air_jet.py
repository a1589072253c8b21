"""Carrier air jet: a decaying round free jet and Schiller-Naumann drag on every particle.

The air velocity field (a steady, axisymmetric, incompressible round free jet issuing from
the nozzle outlet of diameter D with exit speed u0 along the unit axis a):

* axial distance from the outlet s = (x - x_out) . a [m], radial distance r = |x - x_out - s a|;
* centreline speed (virtual origin at the outlet, x0 = 0, so the law is continuous):

      u_c(s) = u0                    for s <= B D  (potential core),
      u_c(s) = u0 B D / s            for s >  B D  (self-similar far field),

  Pope, *Turbulent Flows* (2000), §5.1, eq. (5.6) and Table 5.1: u_c/u0 = B d/(x - x0) with
  B ≈ 5.8 (Hussein, Capp & George 1994, J. Fluid Mech. 258: B = 5.8, S = 0.094; Panchapakesan &
  Lumley 1993: B = 6.06, S = 0.096);
* radial profile: Gaussian with half-width r_1/2 (where u = u_c / 2),

      u(s, r) = u_c(s) exp(-ln 2 (r / r_1/2)^2),    r_1/2(s) = max(D/2, S s),

  S ≈ 0.094 the spreading rate (Pope eq. 5.9 and Fig. 5.6; the self-similar profile is close
  to this Gaussian out to about 2 r_1/2).  The half-velocity radius grows at atan(0.094) =
  5.4 deg; the visible edge (about 2.5 r_1/2, u ≈ 1 % of u_c) at about 13 deg, the "spreads at
  about 14 deg" of docs/physics.md §5.  Near the outlet the half-width is held at D/2 (the nozzle
  radius) until S s exceeds it, at s = D/(2 S) ≈ 5.3 D, close to the end of the core.
  Upstream of the outlet (s < 0, inside the nozzle) the outlet profile is used.
  The air velocity is along a everywhere (the jet's radial velocity, a few per cent of u_c,
  is left out), and the jet is not deflected by the target wall (no stagnation region).

Drag on a sphere of diameter d = 2R, velocity v, in air of velocity u (w = u - v):

      F = 1/2 rho_air C_d (pi d^2 / 4) |w| w                                  [N]
      C_d = 24/Re (1 + 0.15 Re^0.687)   for Re <= 1000,   0.44 above,
      Re = rho_air |w| d / mu_air,

Schiller & Naumann (1933), VDI Zeitschrift 77, 318; as written in Clift, Grace & Weber,
*Bubbles, Drops and Particles* (1978), Table 5.2, and docs/physics.md §5.  The low-Re branch is
evaluated as C_d |w| = 24 mu/(rho d) (1 + 0.15 Re^0.687), which has no 0/0 at w = 0.
Defaults rho_air = 1.2 kg/m^3, mu_air = 1.8e-5 Pa s (air near 20 °C).

The term is off when u0 = 0, unless ``still_air`` is set, in which case particles feel drag
against still air.  Every parameter lives in a Taichi field: switching the jet on, changing
its speed, spreading or position never recompiles the step.
"""

import math

import numpy as np
import taichi as ti

from ..errors import SettingError

LN2 = math.log(2.0)
PI = math.pi


@ti.data_oriented
class AirJet:
    """Round free air jet from a nozzle outlet, with Schiller-Naumann drag on the particles.

    Args:
        u0: exit (and potential-core) air speed [m/s]; 0 switches the jet off.
        diameter: outlet diameter D [m].
        origin: centre of the outlet [m].
        axis: jet direction (normalised here).
        core_B: decay constant B [-] of u_c/u0 = B D / s (Pope 2000: 5.8).
        spread: spreading rate S [-] of r_1/2 = S s (Pope 2000: 0.094).
        rho_air: air density [kg/m^3].
        mu_air: air dynamic viscosity [Pa s].
        still_air: with u0 = 0, apply drag against still air (True) or nothing (False).
    """

    name = "air_jet"

    def __init__(
        self,
        u0: float = 0.0,
        diameter: float = 0.05,
        origin=(0.0, 0.0, 0.0),
        axis=(1.0, 0.0, 0.0),
        core_B: float = 5.8,
        spread: float = 0.094,
        rho_air: float = 1.2,
        mu_air: float = 1.8e-5,
        still_air: bool = False,
    ) -> None:
        self.sim = None
        self._host: dict = {}
        self.set(
            u0=u0,
            diameter=diameter,
            origin=origin,
            axis=axis,
            core_B=core_B,
            spread=spread,
            rho_air=rho_air,
            mu_air=mu_air,
            still_air=still_air,
        )

    # ------------------------------------------------------------------ host side
    def set(self, **kw) -> None:
        """Change parameters at run time (no recompilation); keywords as in the constructor."""
        allowed = ("u0", "diameter", "origin", "axis", "core_B", "spread", "rho_air", "mu_air", "still_air")
        for k, v in kw.items():
            if k not in allowed:
                raise SettingError(f"air_jet.{k}", v, "one of " + ", ".join(allowed))
            if k in ("origin", "axis"):
                vec = np.asarray(v, dtype=float).reshape(3)
                if not np.all(np.isfinite(vec)):
                    raise SettingError(f"air_jet.{k}", v, "a finite 3-vector")
                if k == "axis":
                    nrm = float(np.linalg.norm(vec))
                    if nrm == 0.0:
                        raise SettingError("air_jet.axis", v, "a non-zero direction")
                    vec = vec / nrm
                self._host[k] = tuple(float(c) for c in vec)
            elif k == "still_air":
                self._host[k] = bool(v)
            else:
                v = float(v)
                lo_ok = v >= 0.0 if k == "u0" else v > 0.0
                if not (lo_ok and math.isfinite(v)):
                    raise SettingError(f"air_jet.{k}", v, ">= 0" if k == "u0" else "a finite value > 0")
                self._host[k] = v
        if self.sim is not None:
            self._push()

    @property
    def params(self) -> dict:
        """The current parameters (host copy)."""
        return dict(self._host)

    @property
    def on(self) -> bool:
        return self._host["u0"] > 0.0 or self._host["still_air"]

    def bind(self, sim) -> None:
        self.sim = sim
        r = sim.real
        self.origin = ti.Vector.field(3, r, ())
        self.axis = ti.Vector.field(3, r, ())
        self.u0 = ti.field(r, ())
        self.diam = ti.field(r, ())
        self.core_B = ti.field(r, ())
        self.spread = ti.field(r, ())
        self.rho = ti.field(r, ())
        self.mu = ti.field(r, ())
        self.active = ti.field(ti.i32, ())
        self._push()

    def _push(self) -> None:
        h = self._host
        self.origin[None] = h["origin"]
        self.axis[None] = h["axis"]
        self.u0[None] = h["u0"]
        self.diam[None] = h["diameter"]
        self.core_B[None] = h["core_B"]
        self.spread[None] = h["spread"]
        self.rho[None] = h["rho_air"]
        self.mu[None] = h["mu_air"]
        self.active[None] = int(self.on)

    # ------------------------------------------------------------------ the physics
    @ti.func
    def air_velocity(self, p):
        """Air velocity [m/s] at point p [m] (zero with u0 = 0)."""
        a = self.axis[None]
        rel = p - self.origin[None]
        s = rel.dot(a)
        rad2 = (rel - s * a).norm_sqr()
        d = self.diam[None]
        core = self.core_B[None] * d
        uc = self.u0[None]
        if s > core:
            uc *= core / s
        rh = ti.max(0.5 * d, self.spread[None] * s)
        return uc * ti.exp(-LN2 * rad2 / (rh * rh)) * a

    @ti.func
    def drag(self, w, d):
        """Schiller-Naumann drag [N] on a sphere of diameter d [m] with air velocity w [m/s]
        relative to it."""
        f = ti.Vector([0.0, 0.0, 0.0])
        wn = w.norm()
        if wn > 0.0:
            rho = self.rho[None]
            mu = self.mu[None]
            re = rho * wn * d / mu
            cdw = 0.44 * wn  # C_d |w|
            if re <= 1000.0:
                cdw = 24.0 * mu / (rho * d) * (1.0 + 0.15 * ti.pow(re, 0.687))
            f = 0.5 * rho * cdw * (0.25 * PI * d * d) * w
        return f

    @ti.func
    def force(self, sim: ti.template(), i):
        f = ti.Vector([0.0, 0.0, 0.0])
        if self.active[None] != 0:
            x = sim.state.x[i]
            f = self.drag(self.air_velocity(x) - sim.state.v[i], 2.0 * sim.state.r[i])
        return f

    # ------------------------------------------------------------------ queries (tests, plots)
    @ti.kernel
    def _air_at(self, pts: ti.types.ndarray(), out: ti.types.ndarray()):
        for k in range(pts.shape[0]):
            u = self.air_velocity(ti.Vector([pts[k, 0], pts[k, 1], pts[k, 2]]))
            for c in ti.static(range(3)):
                out[k, c] = u[c]

    def air_velocity_at(self, points) -> np.ndarray:
        """Air velocity [m/s] at an (n, 3) array of points [m]."""
        pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        out = np.zeros_like(pts)
        if self.sim is None:
            raise SettingError("air_jet", None, "a term added to a simulation (add_force) before querying it")
        self._air_at(pts, out)
        return out

    @ti.kernel
    def _forces_now(self, sim: ti.template(), out: ti.types.ndarray()):
        for i in range(sim.state.n_used[None]):
            f = ti.Vector([0.0, 0.0, 0.0])
            if sim.state.active[i] != 0:
                f = self.force(sim, i)
            for c in ti.static(range(3)):
                out[i, c] = f[c]

    def forces(self) -> np.ndarray:
        """The drag force [N] on every particle in use, now, as the step would compute it."""
        out = np.zeros((self.sim.state.count, 3))
        if self.sim.state.count:
            self._forces_now(self.sim, out)
        return out
