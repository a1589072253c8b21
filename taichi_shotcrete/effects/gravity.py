"""Gravity: F_i += m_i g  ([N]; g in [m/s^2])."""

import taichi as ti


@ti.data_oriented
class Gravity:
    """Uniform gravity.

    Args:
        g: acceleration vector [m/s^2], e.g. (0, 0, -9.81).
    """

    name = "gravity"

    def __init__(self, g=(0.0, 0.0, -9.81)) -> None:
        self.g_host = tuple(float(c) for c in g)
        self.g = None

    def bind(self, sim) -> None:
        self.sim = sim
        self.g = ti.Vector.field(3, sim.real, ())
        self.g[None] = self.g_host

    def set(self, g) -> None:
        """Change g at run time (no recompilation)."""
        self.g_host = tuple(float(c) for c in g)
        if self.g is not None:
            self.g[None] = self.g_host

    @ti.func
    def force(self, sim: ti.template(), i):
        return sim.state.m[i] * self.g[None]
