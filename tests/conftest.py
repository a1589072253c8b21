"""One Taichi initialisation per test session: CPU, one thread (bitwise repeatable), f64."""

import os

import pytest

os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")


@pytest.fixture(scope="session", autouse=True)
def taichi_runtime():
    from taichi_shotcrete import runtime

    return runtime.init(arch="cpu", precision="f64", threads=1)
