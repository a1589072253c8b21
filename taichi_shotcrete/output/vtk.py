"""VTU snapshots and a PVD time series of a spray, for ParaView or pyvista.

Files in the series folder (every file is written to a temporary name and renamed with
``os.replace``, so a run killed at any moment leaves only complete files):

====================  ===========================================================
``spray.pvd``         the collection: one ``DataSet`` per frame and part with its physical
                      time [s]; rewritten after every frame
``particles_NNNN.vtu``  one vertex cell per active particle; point data below
``bonds_NNNN.vtu``    one line cell per bond slot in use (owner to partner, or owner to its
                      anchor on the wall); cell data below
``walls.vtu``         the walls and the nozzle as triangles (written once)
``scene.json``        geometry and colour ranges the renderer needs (written once)
====================  ===========================================================

Particle point data (ParaView names): ``radius`` [m], ``velocity`` [m/s],
``angular_velocity`` [rad/s], ``speed`` [m/s], ``material`` (index), ``state``
(0 in nozzle, 1 in flight, 2 stuck, 3 rebounded; :data:`STATE_NAMES`), ``contacts``
(overlapping particles and walls now), ``id`` (particle index in the simulation).
Bond cell data: ``state`` (1 intact, 2 broken in tension, 3 broken in shear), ``to_wall``
(1 for a particle-wall bond), ``fn`` [N], ``fs`` [N] (vector), ``fs_mag`` [N], ``mt`` [N m],
``mb_mag`` [N m] (force and moments on the partner, ``Simulation.bonds``).

PVD format: the ParaView collection file, https://www.paraview.org/Wiki/ParaView/Data_formats
(``<VTKFile type="Collection"><Collection><DataSet timestep part file/>``).
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from ..errors import SettingError

IN_NOZZLE, IN_FLIGHT, STUCK, REBOUNDED = 0, 1, 2, 3
STATE_NAMES = ("in nozzle", "in flight", "stuck", "rebounded")
PVD_NAME = "spray.pvd"
WALLS_NAME = "walls.vtu"
SCENE_NAME = "scene.json"


def _atomic_write_mesh(path: Path, mesh) -> None:
    import meshio

    tmp = path.with_name(path.name + ".tmp")
    meshio.write(str(tmp), mesh, file_format="vtu", binary=True)
    os.replace(tmp, path)


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def contact_counts(sim, snap: dict) -> np.ndarray:
    """Overlapping particles and walls of every particle now (numpy, from the Verlet pairs)."""
    n = len(snap["x"])
    x, r, act = snap["x"], snap["r"], snap["active"] != 0
    cnt = np.zeros(n, dtype=np.int32)
    pairs = sim.nbr.pairs() if sim.nbr is not None else np.zeros((0, 2), np.int64)
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        touch = (np.linalg.norm(x[j] - x[i], axis=1) < r[i] + r[j]) & act[i] & act[j]
        np.add.at(cnt, i[touch], 1)
        np.add.at(cnt, j[touch], 1)
    for wall in sim.walls.walls:
        cnt += (act & (_wall_distance(wall, x) < r)).astype(np.int32)
    return cnt


def _wall_distance(wall, x: np.ndarray) -> np.ndarray:
    """Distance of points to a wall's surface [m] (numpy twin of ``WallSet.surface``)."""
    from ..walls import Plane

    if isinstance(wall, Plane):
        return (x - np.asarray(wall.point)) @ np.asarray(wall.normal)
    e = np.asarray(wall.axis)
    rel = x - np.asarray(wall.apex)
    s = rel @ e
    rho = np.linalg.norm(rel - s[:, None] * e, axis=1)
    ds, dr = wall.length, wall.r1 - wall.r0
    t = np.clip((s * ds + (rho - wall.r0) * dr) / (ds * ds + dr * dr), 0.0, 1.0)
    return np.hypot(s - t * ds, rho - (wall.r0 + t * dr))


def _wall_anchor(wall, x: np.ndarray) -> np.ndarray:
    """Closest surface point of a wall to each point (for drawing particle-wall bonds)."""
    from ..walls import Plane

    if isinstance(wall, Plane):
        n = np.asarray(wall.normal)
        return x - ((x - np.asarray(wall.point)) @ n)[:, None] * n
    e = np.asarray(wall.axis)
    a = np.asarray(wall.apex)
    rel = x - a
    s = rel @ e
    radial = rel - s[:, None] * e
    rho = np.linalg.norm(radial, axis=1)
    rhat = radial / np.where(rho > 0, rho, 1.0)[:, None]
    ds, dr = wall.length, wall.r1 - wall.r0
    t = np.clip((s * ds + (rho - wall.r0) * dr) / (ds * ds + dr * dr), 0.0, 1.0)
    return a + (t * ds)[:, None] * e + (wall.r0 + t * dr)[:, None] * rhat


def particles_mesh(snap: dict, state: np.ndarray, contacts: np.ndarray):
    """meshio mesh of the active particles: vertex cells, point data (module docstring)."""
    import meshio

    act = np.flatnonzero(snap["active"] != 0)
    pts = snap["x"][act].astype(np.float64)
    v = snap["v"][act].astype(np.float64)
    point_data = {
        "radius": snap["r"][act].astype(np.float64),
        "velocity": v,
        "angular_velocity": snap["w"][act].astype(np.float64),
        "speed": np.linalg.norm(v, axis=1),
        "material": snap["mat"][act].astype(np.int32),
        "state": state[act].astype(np.int32),
        "contacts": contacts[act].astype(np.int32),
        "id": act.astype(np.int32),
    }
    cells = [meshio.CellBlock("vertex", np.arange(len(act), dtype=np.int64).reshape(-1, 1))]
    return meshio.Mesh(pts, cells, point_data=point_data)


def bonds_mesh(sim, snap: dict):
    """meshio mesh of the bond slots in use: line cells, cell data (module docstring)."""
    import meshio

    b = sim.bonds()
    x, act = snap["x"], snap["active"] != 0
    own, par = np.asarray(b["owner"], np.int64), np.asarray(b["partner"], np.int64)
    keep = act[own] & np.where(par >= 0, act[np.maximum(par, 0)], True)
    own, par = own[keep], par[keep]
    n = len(own)
    pts = np.zeros((2 * n, 3))
    pts[0::2] = x[own]
    to_wall = par < 0
    pts[1::2][~to_wall] = x[par[~to_wall]]
    for w, wall in enumerate(sim.walls.walls):
        sel = par == -(w + 1)
        if sel.any():
            pts[1::2][sel] = _wall_anchor(wall, x[own[sel]])
    lines = np.arange(2 * n, dtype=np.int64).reshape(-1, 2)
    if n:
        fs = np.asarray(b["fs"])[keep].astype(np.float64)
        cd = {
            "state": np.asarray(b["state"])[keep].astype(np.int32),
            "to_wall": to_wall.astype(np.int32),
            "fn": np.asarray(b["fn"])[keep].astype(np.float64),
            "fs": fs,
            "fs_mag": np.linalg.norm(fs, axis=1),
            "mt": np.asarray(b["mt"])[keep].astype(np.float64),
            "mb_mag": np.linalg.norm(np.asarray(b["mb"])[keep], axis=1).astype(np.float64),
        }
    else:
        cd = {
            "state": np.zeros(0, np.int32),
            "to_wall": np.zeros(0, np.int32),
            "fn": np.zeros(0),
            "fs": np.zeros((0, 3)),
            "fs_mag": np.zeros(0),
            "mt": np.zeros(0),
            "mb_mag": np.zeros(0),
        }
    return meshio.Mesh(pts, [meshio.CellBlock("line", lines)], cell_data={k: [v] for k, v in cd.items()})


def walls_mesh(sim):
    """meshio mesh of every wall's display triangles, cell data ``wall`` (index) and
    ``kind`` (0 plane, 1 cone) and ``target`` (1 for the last plane added, the target wall)."""
    import meshio

    from ..walls import Plane

    pts, tris, wid, kind = [], [], [], []
    off = 0
    for k, wall in enumerate(sim.walls.walls):
        p, t = wall.mesh()
        pts.append(p)
        tris.append(t + off)
        off += len(p)
        wid += [k] * len(t)
        kind += [0 if isinstance(wall, Plane) else 1] * len(t)
    if not pts:
        pts, tris = [np.zeros((0, 3))], [np.zeros((0, 3), np.int64)]
    wid = np.asarray(wid, np.int32)
    return meshio.Mesh(
        np.vstack(pts),
        [meshio.CellBlock("triangle", np.vstack(tris).astype(np.int64))],
        cell_data={"wall": [wid], "kind": [np.asarray(kind, np.int32)]},
    )


def read_pvd(path: str | os.PathLike) -> list[dict]:
    """Entries of a PVD collection: dicts with ``time`` [s], ``part`` and ``file`` (absolute)."""
    path = Path(path)
    root = ET.parse(path).getroot()
    out = []
    for ds in root.iter("DataSet"):
        out.append(
            {
                "time": float(ds.get("timestep")),
                "part": int(ds.get("part", 0)),
                "file": str(path.parent / ds.get("file")),
            }
        )
    return out


class VtuSeries:
    """A VTU/PVD series in ``folder`` (see the module docstring for the names).

    Args:
        folder: output folder (created).
        resume_time: continue a series after a checkpoint taken at this simulated time
            [s]: frames after it (written before a kill, and about to be written again) are
            dropped from the collection and their numbers reused.
    """

    def __init__(self, folder: str | os.PathLike, resume_time: float | None = None) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.frames: list[tuple[float, str, str]] = []  # (time, particles file, bonds file)
        pvd = self.folder / PVD_NAME
        if resume_time is not None and pvd.exists():
            by_time: dict[float, dict[int, str]] = {}
            for e in read_pvd(pvd):
                if e["time"] <= resume_time * (1 + 1e-12) + 1e-15:
                    by_time.setdefault(e["time"], {})[e["part"]] = os.path.basename(e["file"])
            for t in sorted(by_time):
                d = by_time[t]
                if 0 in d and 1 in d:
                    self.frames.append((t, d[0], d[1]))
        self.walls_written = (self.folder / WALLS_NAME).exists() and resume_time is not None

    def write_static(self, sim, info: dict) -> None:
        """Walls and nozzle (``walls.vtu``) and the renderer's ``scene.json`` (``info``: the
        scene's geometry and colour ranges, with the state names added), once."""
        if self.walls_written:
            return
        _atomic_write_mesh(self.folder / WALLS_NAME, walls_mesh(sim))
        _atomic_write_text(
            self.folder / SCENE_NAME, json.dumps(dict(info) | {"states": list(STATE_NAMES)}, indent=1)
        )
        self.walls_written = True

    def write_frame(self, sim, state: np.ndarray) -> str:
        """Write the particles (``state``: each one's state code, :data:`STATE_NAMES`) and bonds
        now and rewrite the collection; returns the particles file's path."""
        snap = sim.state.snapshot()
        k = len(self.frames)
        pname, bname = f"particles_{k:04d}.vtu", f"bonds_{k:04d}.vtu"
        _atomic_write_mesh(self.folder / pname, particles_mesh(snap, state, contact_counts(sim, snap)))
        _atomic_write_mesh(self.folder / bname, bonds_mesh(sim, snap))
        self.frames.append((float(sim.time), pname, bname))
        self.write_pvd()
        return str(self.folder / pname)

    def write_pvd(self) -> None:
        lines = [
            '<?xml version="1.0"?>',
            '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
            "  <Collection>",
        ]
        for t, p, b in self.frames:
            for part, f in ((0, p), (1, b), (2, WALLS_NAME)):
                lines.append(f'    <DataSet timestep="{t!r}" group="" part="{part}" file="{f}"/>')
        lines += ["  </Collection>", "</VTKFile>", ""]
        _atomic_write_text(self.folder / PVD_NAME, "\n".join(lines))


def check_every(name: str, value: float, allow_zero: bool = True) -> float:
    """A cadence in simulated seconds, checked: >= 0 (0: every step) or > 0."""
    v = float(value)
    ok = (v >= 0 if allow_zero else v > 0) and np.isfinite(v)
    if not ok:
        raise SettingError(
            name, value, ">= 0 s simulated (0: every step)" if allow_zero else "> 0 s simulated"
        )
    return v
