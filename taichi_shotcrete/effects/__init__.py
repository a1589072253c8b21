"""Optional physics, one force term per file; each adds into the force array.

``CANDIDATES`` (``candidates.py``) lists the candidate effects of issue 7 (PHYSICS.md §5) with
the scene settings each one controls, their "off" values and plausible ranges.
"""

from .air_jet import AirJet
from .candidates import CANDIDATES, Candidate
from .gravity import Gravity

__all__ = ["CANDIDATES", "AirJet", "Candidate", "Gravity"]
