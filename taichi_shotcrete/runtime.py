"""The one place where Taichi is initialised.

Taichi may be initialised only once per process: a second ``ti.init`` invalidates every
field already allocated (measured here with taichi 1.7.4: touching one afterwards crashed
the process).  :func:`init` therefore remembers the settings of the first call and raises
:class:`~taichi_shotcrete.errors.SettingError` if a later call asks for different ones.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from .errors import SettingError

_ARCHES = ("cpu", "cuda", "gpu", "vulkan")
_PRECISIONS = ("f32", "f64")


@dataclass(frozen=True)
class RuntimeSettings:
    """Settings of the Taichi runtime.

    Attributes:
        arch: ``cpu`` (default), ``cuda``, ``gpu`` (best available) or ``vulkan``.
        precision: floating point type of every real field, ``f64`` (default) or ``f32``.
            f32 resolves only about 0.1 um at 1 m from the origin.
        threads: CPU threads (``None``: all cores).  One thread gives bitwise repeatable runs.
        debug: Taichi's bounds-checked debug mode (slow).
    """

    arch: str = "cpu"
    precision: str = "f64"
    threads: int | None = None
    debug: bool = False


_current: RuntimeSettings | None = None


def init(
    arch: str = "cpu",
    precision: str = "f64",
    threads: int | None = None,
    debug: bool = False,
) -> RuntimeSettings:
    """Initialise Taichi once for this process and return the settings in force.

    Calling again with the same settings is a no-op; different settings raise.
    """
    global _current
    if arch not in _ARCHES:
        raise SettingError("arch", arch, f"one of {', '.join(_ARCHES)}")
    if precision not in _PRECISIONS:
        raise SettingError("precision", precision, "f32 or f64")
    if threads is not None and (not isinstance(threads, int) or threads < 1):
        raise SettingError("threads", threads, "an integer >= 1, or None for all cores")
    wanted = RuntimeSettings(arch, precision, threads, debug)
    if _current is not None:
        if wanted != _current:
            raise SettingError(
                "runtime",
                wanted,
                f"the settings already in force in this process ({_current}); "
                "Taichi can be initialised only once per process",
            )
        return _current

    import taichi as ti

    kwargs: dict = dict(
        arch={"cpu": ti.cpu, "cuda": ti.cuda, "gpu": ti.gpu, "vulkan": ti.vulkan}[arch],
        default_fp=ti.f64 if precision == "f64" else ti.f32,
        default_ip=ti.i32,
        debug=debug,
        offline_cache=True,
        log_level=ti.WARN,
    )
    cache = os.environ.get("TAICHI_SHOTCRETE_CACHE")
    if cache:
        kwargs["offline_cache_file_path"] = cache
    if threads is not None and arch == "cpu":
        kwargs["cpu_max_num_threads"] = threads
    ti.init(**kwargs)
    _current = wanted
    return wanted


def ensure_init() -> RuntimeSettings:
    """Initialise with defaults unless already initialised."""
    return _current if _current is not None else init()


def current() -> RuntimeSettings | None:
    """The settings in force, or ``None`` before :func:`init`."""
    return _current


def real():
    """The Taichi real type of the current precision."""
    import taichi as ti

    s = ensure_init()
    return ti.f64 if s.precision == "f64" else ti.f32


def np_real():
    """The numpy dtype matching :func:`real`."""
    import numpy as np

    s = ensure_init()
    return np.float64 if s.precision == "f64" else np.float32
