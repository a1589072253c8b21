"""Particle state as Taichi fields (structure of arrays) with an explicit capacity.

All quantities in SI units:

========  =========================================  ========
field     meaning                                    unit
========  =========================================  ========
x         centre position                            [m]
v         velocity (at the half step, leapfrog)      [m/s]
w         angular velocity                           [rad/s]
f         force accumulated this step                [N]
t         torque accumulated this step               [N m]
r         radius                                     [m]
m         mass                                       [kg]
inertia   moment of inertia, 2/5 m r^2 (solid ball)  [kg m^2]
mat       material index                             [-]
active    1 in the simulation, 0 removed/unused      [-]
asleep    1 at rest in a deposit, not integrated     [-]
f_last    the last step's force, before damping      [N]
========  =========================================  ========
"""

import numpy as np
import taichi as ti

from .errors import SettingError


@ti.data_oriented
class ParticleState:
    """Particle fields with room for ``capacity`` particles (``asleep`` only with ``sleep``,
    ``f_last`` only with ``keep_force``)."""

    def __init__(self, capacity: int, real, sleep: bool = False, keep_force: bool = False) -> None:
        if not (isinstance(capacity, (int, np.integer)) and capacity >= 1):
            raise SettingError("capacity", capacity, "an integer >= 1 (particles)")
        self.capacity = int(capacity)
        n = self.capacity
        self.real = real
        self.x = ti.Vector.field(3, real, n)
        self.v = ti.Vector.field(3, real, n)
        self.w = ti.Vector.field(3, real, n)
        self.f = ti.Vector.field(3, real, n)
        self.t = ti.Vector.field(3, real, n)
        self.r = ti.field(real, n)
        self.m = ti.field(real, n)
        self.inertia = ti.field(real, n)
        self.mat = ti.field(ti.i32, n)
        self.active = ti.field(ti.i32, n)
        self.fixed = ti.field(ti.i32, n)  # 1: velocity prescribed (forces ignored)
        self.bondable = ti.field(ti.i32, n)  # 0: forms no new bonds (e.g. still in the nozzle)
        self.alpha_p = ti.field(real, n)  # local damping of this particle; < 0: its material's
        self.anchored = ti.field(ti.i32, n)  # 1: bonded to a wall through intact bonds (contact/bonds.py)
        # 1: asleep (simulation.py ``sleep``): not integrated; declared only where sleep is compiled in
        self.asleep = ti.field(ti.i32, n) if sleep else None
        # the total force of the last step, before damping (integrate.py ``advance``): whether a
        # particle is at equilibrium before it sleeps; only where ``keep_force`` compiles it in
        self.f_last = ti.Vector.field(3, real, n) if keep_force else None
        self.count = 0  # particles ever added (slots 0..count-1 used)
        self.n_used = ti.field(ti.i32, ())  # the same count, for kernels

    def add(self, x, r, mat, density, v=None, w=None) -> np.ndarray:
        """Append particles from numpy arrays; returns their indices.

        Args:
            x: (k, 3) positions [m]; r: (k,) radii [m] (> 0); mat: material index or (k,)
            density: [kg/m^3] scalar or (k,); v, w: (k, 3) velocities [m/s], [rad/s].
        """
        x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
        k = len(x)
        r = np.broadcast_to(np.asarray(r, dtype=np.float64), (k,)).copy()
        if k == 0:
            return np.zeros(0, dtype=np.int64)
        bad = np.flatnonzero(~(r > 0) | ~np.isfinite(r))
        if bad.size:
            raise SettingError(
                "radius", float(r[bad[0]]), "a finite value > 0 [m]", f"particle {bad[0]} of this batch"
            )
        if not np.all(np.isfinite(x)):
            i = int(np.flatnonzero(~np.isfinite(x).all(1))[0])
            raise SettingError("position", tuple(x[i]), "finite coordinates", f"particle {i} of this batch")
        if self.count + k > self.capacity:
            raise SettingError(
                "capacity",
                self.capacity,
                f"at least {self.count + k} (particles); raise the simulation's capacity",
            )
        rho = np.broadcast_to(np.asarray(density, dtype=np.float64), (k,))
        m = rho * 4.0 / 3.0 * np.pi * r**3
        sl = slice(self.count, self.count + k)
        self._write(self.x, sl, x)
        self._write(self.v, sl, np.zeros((k, 3)) if v is None else np.asarray(v, float).reshape(k, 3))
        self._write(self.w, sl, np.zeros((k, 3)) if w is None else np.asarray(w, float).reshape(k, 3))
        self._write(self.r, sl, r)
        self._write(self.m, sl, m)
        self._write(self.inertia, sl, 0.4 * m * r**2)
        self._write(self.mat, sl, np.broadcast_to(np.asarray(mat, dtype=np.int32), (k,)))
        self._write(self.active, sl, np.ones(k, dtype=np.int32))
        self._write(self.bondable, sl, np.ones(k, dtype=np.int32))
        self._write(self.alpha_p, sl, -np.ones(k))
        self._write(self.anchored, sl, np.zeros(k, dtype=np.int32))
        if self.asleep is not None:
            self._write(self.asleep, sl, np.zeros(k, dtype=np.int32))
        idx = np.arange(self.count, self.count + k)
        self.count += k
        self.n_used[None] = self.count
        return idx

    @staticmethod
    def _write(fld, sl, values) -> None:
        full = fld.to_numpy()
        full[sl] = values
        fld.from_numpy(full)

    def clear(self) -> None:
        """Remove every particle (fields are zeroed; nothing recompiles)."""
        for fld in (self.x, self.v, self.w, self.f, self.t, self.r, self.m, self.inertia):
            fld.fill(0)
        self.mat.fill(0)
        self.active.fill(0)
        self.fixed.fill(0)
        self.bondable.fill(0)
        self.alpha_p.fill(-1.0)
        self.anchored.fill(0)
        if self.asleep is not None:
            self.asleep.fill(0)
        if self.f_last is not None:
            self.f_last.fill(0)
        self.count = 0
        self.n_used[None] = 0

    def snapshot(self) -> dict[str, np.ndarray]:
        """Whole-array copies of the used slots as numpy arrays."""
        n = self.count
        out = {}
        for name in ("x", "v", "w", "f", "t", "r", "m", "inertia", "mat", "active"):
            out[name] = getattr(self, name).to_numpy()[:n]
        return out

    def load(self, snap: dict[str, np.ndarray]) -> None:
        """Restore the used slots from :meth:`snapshot` output."""
        n = len(snap["x"])
        if n > self.capacity:
            raise SettingError("capacity", self.capacity, f"at least {n} to load this state")
        for name, arr in snap.items():
            fld = getattr(self, name)
            full = fld.to_numpy()
            full[:] = 0
            full[:n] = arr
            fld.from_numpy(full)
        self.count = n
        self.n_used[None] = n
