"""Checkpoints: the full state of a spray run in one ``.npz`` file, and its restoration.

What is saved, so that a resumed run takes exactly the steps an uninterrupted one takes
(bitwise on one thread):

* every Taichi field owned by the :class:`~taichi_shotcrete.simulation.Simulation`, its
  particle state, its wall set, its neighbour search (Verlet lists, contact history, the
  reference positions of the last build and both grid levels' bins) and its force terms,
  found by walking their attributes (``to_numpy`` / ``from_numpy``, whole arrays), so a field
  added later is saved without a change here;
* the Python-side numbers of the simulation (``time``, ``steps``, particle count, number of
  builds, ``dt_requested``, the writers' next times, the force terms' host copies such as
  ``Gravity.g_host``);
* the caller's arrays and values (the scene's: ``left_nozzle``, the deposit damping's
  stuck-since times, mass removed before launch, relaxation report, timings, its settings and
  seed, which must match on resume) and its run-loop state (``arrived_at``, the frame counter,
  ...).

A checkpoint is taken only at a chunk boundary of ``SprayScene.run`` (before the next
``sim.step(chunk)``) and written (``np.savez_compressed``) to a temporary name, then renamed (``os.replace``).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from ..errors import SettingError

FORMAT = 2  # 2: the simulation's fields under their owners (tables, contacts, bonds, checks)


def _is_field(v) -> bool:
    from taichi.lang.field import Field

    return isinstance(v, Field)


def owners(sim) -> dict[str, object]:
    """The objects whose Taichi fields make up the state, by a stable name."""
    out: dict[str, object] = {
        "sim": sim,
        "state": sim.state,
        "walls": sim.walls,
        "tables": sim.tables,
        "contacts": sim.contact_loops,
        "checks": sim.checks,
    }
    if sim.bond_store is not None:
        out["bonds"] = sim.bond_store
    if sim.nbr is not None:
        out["nbr"] = sim.nbr
        for lvl in ("fine", "coarse"):
            g = getattr(sim.nbr, lvl, None)
            if g is not None:
                out[f"nbr.{lvl}"] = g
    for k, term in enumerate(sim.forces):
        out[f"force{k}.{type(term).__name__}"] = term
    return out


def fields(sim) -> dict[str, object]:
    """Every Taichi field of :func:`owners`, as ``owner:attribute`` -> field (a field two
    owners hold, such as the walls' force accumulator, under the first owner only)."""
    out, seen = {}, set()
    for oname, obj in owners(sim).items():
        for attr, v in sorted(vars(obj).items()):
            if _is_field(v) and id(v) not in seen:
                seen.add(id(v))
                out[f"{oname}:{attr}"] = v
    return out


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def save(
    path: str | os.PathLike,
    sim,
    loop: dict,
    scene_arrays: dict | None = None,
    scene_values: dict | None = None,
) -> dict:
    """Write the simulation's full state, the caller's arrays and values (the scene's part:
    ``SprayScene.checkpoint_state``) and the run-loop state ``loop`` (JSON-able) to ``path``.

    Returns ``{"path", "bytes", "seconds"}``.
    """
    t0 = time.perf_counter()
    if not sim.prepared:
        raise SettingError("checkpoint", str(path), "a checkpoint of a prepared (launched) run")
    arrays = {f"f/{k}": fld.to_numpy() for k, fld in fields(sim).items()}
    for k, a in (scene_arrays or {}).items():
        arrays[f"scene/{k}"] = np.asarray(a)
    py = {
        "format": FORMAT,
        "sim": {
            "time": sim.time,
            "steps": sim.steps,
            "count": sim.state.count,
            "builds": sim.nbr.builds,
            "dt_requested": sim.dt_requested,
            "writers_next": [w.next_time for w in sim.writers],
        },
        "terms": [_jsonable({k: v for k, v in vars(t).items() if k.endswith("_host")}) for t in sim.forces],
        "scene": _jsonable(scene_values or {}),
        "loop": _jsonable(loop),
    }
    arrays["py"] = np.frombuffer(json.dumps(py).encode(), dtype=np.uint8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)  # grid cell arrays are mostly zeros
    os.replace(tmp, path)
    return {"path": str(path), "bytes": path.stat().st_size, "seconds": time.perf_counter() - t0}


def read_info(path: str | os.PathLike) -> dict:
    """The Python-side part of a checkpoint (settings, times, loop state)."""
    with np.load(path) as z:
        return json.loads(bytes(z["py"]).decode())


def load(path: str | os.PathLike, sim, expect: dict | None = None) -> dict:
    """Restore a checkpoint into a simulation built with the same settings, prepared and
    launched (``SprayScene.relaunch_from_checkpoint``); ``expect``: values the saved scene
    values must equal (the settings and the seed).  Returns the saved ``loop`` state, the
    writers' next times and the scene's ``arrays`` and ``values``.

    Every field is overwritten, including the neighbour lists and the ``rebuild`` flag, so the
    next step does what the uninterrupted run's next step did (no extra rebuild).
    """
    with np.load(path) as z:
        py = json.loads(bytes(z["py"]).decode())
        if py.get("format") != FORMAT:
            raise SettingError("checkpoint", str(path), f"a checkpoint of format {FORMAT}")
        for k, v in (expect or {}).items():
            if py["scene"].get(k) != _jsonable(v):
                raise SettingError(
                    "--resume",
                    str(path),
                    "a checkpoint of the same settings and seed",
                    "the run folder's settings.json does not match this checkpoint",
                )
        flds = fields(sim)
        stored = {k[2:] for k in z.files if k.startswith("f/")}
        if stored != set(flds):
            missing = sorted(set(flds) ^ stored)[:4]
            raise SettingError(
                "checkpoint",
                str(path),
                "a checkpoint of this version of the simulation",
                f"fields differ: {missing}",
            )
        for k, fld in flds.items():
            a = z[f"f/{k}"]
            if tuple(a.shape) != tuple(fld.to_numpy().shape):
                raise SettingError(
                    "checkpoint",
                    str(path),
                    "a checkpoint of the same capacities",
                    f"field {k} has shape {a.shape}",
                )
            fld.from_numpy(a)
        scene_arrays = {k[len("scene/") :]: np.array(z[k]) for k in z.files if k.startswith("scene/")}
    s = py["sim"]
    sim.time, sim.steps = float(s["time"]), int(s["steps"])
    sim.state.count = int(s["count"])
    sim.nbr.builds = int(s["builds"])
    sim.dt_requested = s["dt_requested"]
    for t, host in zip(sim.forces, py["terms"]):
        for k, v in host.items():
            setattr(t, k, tuple(v) if isinstance(v, list) else v)
    return {
        "loop": py["loop"],
        "writers_next": s["writers_next"],
        "arrays": scene_arrays,
        "values": py["scene"],
    }
