"""taichi_shotcrete: a discrete element simulator of wet-mix shotcrete spraying on Taichi."""

__version__ = "0.1.0"

from .errors import SettingError, SimulationError
from .materials import LinearContact, Material, MaterialTable
from .runtime import init
from .walls import Cone, Plane

__all__ = [
    "Cone",
    "LinearContact",
    "Material",
    "MaterialTable",
    "Plane",
    "SettingError",
    "SimulationError",
    "init",
]
