"""Neighbour search: the dense grid (:mod:`.grid`) and a brute-force oracle for tests."""

from .brute import brute_force_pairs
from .grid import DenseGrid, NeighborSearch

__all__ = ["DenseGrid", "NeighborSearch", "brute_force_pairs"]
