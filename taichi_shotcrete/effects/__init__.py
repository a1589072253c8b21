"""Optional physics, one force term per file; each adds into the force array.

A term has ``bind(sim)`` and a ``@ti.func force(sim, i)`` (``Simulation.add_force``).  The
shotcrete scene's candidate effects (which settings switch each on) are listed above the
engine, in ``taichi_shotcrete.calibration.candidates``.
"""

from .air_jet import AirJet
from .gravity import Gravity

__all__ = ["AirJet", "Gravity"]
