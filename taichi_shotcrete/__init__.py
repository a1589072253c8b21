"""taichi_shotcrete: a discrete element simulator of wet-mix shotcrete spraying on Taichi.

Importing the package does not import Taichi; the first use of a Taichi-backed name does.
"""

__version__ = "0.1.0"

from .errors import SettingError, SimulationError
from .materials import LinearContact, Material, MaterialTable, ParallelBond
from .runtime import init

_LAZY = {"Cone": "walls", "Plane": "walls", "Simulation": "simulation"}


def __getattr__(name):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'taichi_shotcrete' has no attribute {name!r}")


__all__ = [
    "Cone",
    "LinearContact",
    "Material",
    "MaterialTable",
    "ParallelBond",
    "Plane",
    "SettingError",
    "Simulation",
    "SimulationError",
    "init",
]
