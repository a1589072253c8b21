"""Contact laws, one file each, as pure ``@ti.func`` functions.

* :mod:`.linear` -- PFC ``linear`` (springs, slider, dashpots).
"""

from .linear import linear_force, rotate_into_plane, stiffness

LAWS = {"linear": linear_force}

__all__ = ["LAWS", "linear_force", "rotate_into_plane", "stiffness"]
