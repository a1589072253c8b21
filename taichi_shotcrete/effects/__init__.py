"""Optional physics, one force term per file; each adds into the force array."""

from .gravity import Gravity

__all__ = ["Gravity"]
