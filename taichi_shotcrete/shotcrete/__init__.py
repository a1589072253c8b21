"""The shotcrete application: spraying scene, measurement, replicates, field tests."""

from .settings import PRESETS, SprayConfig, preset

__all__ = ["PRESETS", "SprayConfig", "preset"]
