"""One simulation over several processes: slab domain decomposition (as MPI ranks do).

Why: Taichi's CPU thread pool needs atomic adds for the partner's share of every pair force
(a compare-and-swap loop per component, ~40 % of the threaded force loop, see
``benchmarks/README.md``), while a loop in one thread adds plainly.  Running one serial
runtime per core, each on a slab of the box, keeps the plain adds and uses every core.

Scheme ("newton off" across slab faces, forward communication only):

* Every rank holds all N particles under their global indices.  Particles are dealt to ranks
  once, by equal-count slabs along ``axis`` at the start; a rank integrates its own and
  keeps the others' that lie within W = 2 R_max + skin of one of its own as *ghosts* (active,
  velocity fixed; found on a grid of cells of edge W); the rest are inactive there.
* A pair with a ghost is computed by both ranks (each keeps the force on its own particle),
  so no force is sent back.  The pair owner rule (smaller radius, then lower index) is the
  same in every rank, so both compute it in the same order.
* After each step a rank writes the state of its own particles that are ghosts elsewhere
  into shared memory (double-buffered by step parity), waits for the others, and copies
  its ghosts in.
* Whenever any rank's Verlet list is due (a particle moved more than skin/2 relative to the
  lists' common drift), every rank republishes all its own particles, the ghost sets are
  recomputed, and every rank rebuilds.  The drift (``neighbor/grid.py``) is set from
  everyone's velocities, the one a single process would take, so ghost sets stay complete and
  the run equals the one-process run bitwise (tested).  One way it could part from it, still
  correctly: a ghost's provisional move inside a rank (with its previous velocity, overwritten
  after the exchange) may call for a rebuild one process would not have made.  Own particles
  never change rank: a run where particles travel across the box loses balance, not
  correctness.

Limits (checked): no parallel bonds (a bond's moment sum would need reverse communication),
no writers; wall forces are not summed over ranks.  Synchronisation spins on shared
counters (x86 store order); each rank wants a core of its own.
"""

import os
import time
import traceback
from collections.abc import Callable
from multiprocessing import get_context, shared_memory

import numpy as np

from .errors import SettingError, SimulationError
from .neighbor.grid import NeighborSearch

_SPIN_YIELD = 2000  # spins between sched_yield calls while waiting


# a rank's exchange buffer: per particle x (3), v (3), w (3), active (1), by step parity
_COLS = 10


def _kernels():
    import taichi as ti

    @ti.func
    def put(st: ti.template(), buf: ti.types.ndarray(), b, i):
        for c in ti.static(range(3)):
            buf[b, i, c] = st.x[i][c]
            buf[b, i, 3 + c] = st.v[i][c]
            buf[b, i, 6 + c] = st.w[i][c]
        buf[b, i, 9] = ti.cast(st.active[i], ti.f64)

    @ti.func
    def get(st: ti.template(), buf: ti.types.ndarray(), b, i):
        for c in ti.static(range(3)):
            st.x[i][c] = buf[b, i, c]
            st.v[i][c] = buf[b, i, 3 + c]
            st.w[i][c] = buf[b, i, 6 + c]
        st.active[i] = ti.cast(buf[b, i, 9], ti.i32)

    @ti.kernel
    def step(
        sim: ti.template(),
        ghosts: ti.types.ndarray(),
        sends: ti.types.ndarray(),
        buf: ti.types.ndarray(),
        b_in: ti.i32,
        b_out: ti.i32,
        n_in: ti.i32,
        n_out: ti.i32,
    ) -> ti.i32:
        """Copy the first n_in ghosts in (from buffer b_in), one serial step, copy the
        first n_out particles others need out (to buffer b_out).
        Returns ok + 2 * (rebuild due) + 4 * (lists built)."""
        out = 0
        sim.n_builds[None] = 0
        if n_in >= 0:  # below the top level: every loop runs in the calling thread
            for k in range(n_in):
                get(sim.state, buf, b_in, ghosts[k])
            ok = sim.serial_step()
            for k in range(n_out):
                put(sim.state, buf, b_out, sends[k])
            out = ok + 2 * sim.rebuild[None] + 4 * sim.n_builds[None]
        return out

    @ti.kernel
    def publish(st: ti.template(), idx: ti.types.ndarray(), buf: ti.types.ndarray(), b: ti.i32):
        if b >= 0:
            for k in range(idx.shape[0]):
                put(st, buf, b, idx[k])

    return step, publish


class _Shared:
    """Named shared-memory arrays (created by the parent, attached by the ranks)."""

    def __init__(self, specs: dict, names: dict | None = None):
        self.blocks = {}
        self.arrays = {}
        for key, (shape, dtype) in specs.items():
            nbytes = max(1, int(np.prod(shape)) * np.dtype(dtype).itemsize)
            if names is None:
                shm = shared_memory.SharedMemory(create=True, size=nbytes)
            else:
                shm = shared_memory.SharedMemory(name=names[key])
            self.blocks[key] = shm
            a = np.ndarray(shape, dtype=dtype, buffer=shm.buf)
            if names is None:
                a[...] = 0
            self.arrays[key] = a

    def names(self) -> dict:
        return {k: b.name for k, b in self.blocks.items()}

    def close(self, unlink: bool = False) -> None:
        self.arrays.clear()
        for b in self.blocks.values():
            b.close()
            if unlink:
                try:
                    b.unlink()
                except FileNotFoundError:
                    pass


def deal(coord: np.ndarray, ranks: int) -> np.ndarray:
    """Rank of each particle: equal-count slabs along one coordinate (ties by index)."""
    order = np.argsort(coord, kind="stable")
    out = np.empty(len(coord), dtype=np.int32)
    for p, part in enumerate(np.array_split(order, ranks)):
        out[part] = p
    return out


def _dilate(occ: np.ndarray) -> np.ndarray:
    """Cells within one cell of an occupied one (the 3 x 3 x 3 box), axis by axis."""
    out = occ.copy()
    for a in range(occ.ndim):
        grown = out.copy()
        lo = [slice(None)] * occ.ndim
        hi = [slice(None)] * occ.ndim
        lo[a], hi[a] = slice(1, None), slice(None, -1)
        grown[tuple(lo)] |= out[tuple(hi)]
        grown[tuple(hi)] |= out[tuple(lo)]
        out = grown
    return out


def ghost_sets(x: np.ndarray, active: np.ndarray, owner: np.ndarray, ranks: int, width: float):
    """(ghosts of each rank, own particles of each rank that are ghosts elsewhere).

    Ghosts of rank p: active particles of other ranks with an active particle of p within
    ``width``, found on a grid of cells of edge ``width`` over the active particles' box (two
    particles closer than that lie in neighbouring cells: the cells p occupies, dilated by
    one) and inside p's bounding box grown by ``width``, so the sets stay tight both across a
    flat slab face and when particles of different ranks mix."""
    x = np.asarray(x, dtype=np.float64).reshape(len(owner), -1)
    n, d = x.shape
    empty = [np.zeros(0, dtype=np.int32) for _ in range(ranks)]
    if not active.any():
        return empty, list(empty)
    lo = x[active].min(axis=0)
    cell = np.floor((x - lo) / width).astype(np.int64) + 1  # one cell of padding below
    cell = np.clip(cell, 0, None)
    dims = cell[active].max(axis=0) + 2  # and above
    cell = np.minimum(cell, dims - 1)
    idx = tuple(cell[:, a] for a in range(d))
    ghosts = []
    is_ghost_somewhere = np.zeros(n, dtype=bool)
    for p in range(ranks):
        occ = np.zeros(tuple(dims), dtype=bool)
        own = active & (owner == p)
        occ[tuple(c[own] for c in idx)] = True
        near = _dilate(occ)
        # and inside p's bounding box grown by width (tighter across a flat slab face)
        box = np.ones(n, dtype=bool)
        if own.any():
            blo, bhi = x[own].min(axis=0) - width, x[own].max(axis=0) + width
            box = ((x >= blo) & (x <= bhi)).all(axis=1)
        g = np.flatnonzero(active & (owner != p) & near[idx] & box)
        ghosts.append(g.astype(np.int32))
        is_ghost_somewhere[g] = True
    sends = [np.flatnonzero((owner == p) & is_ghost_somewhere).astype(np.int32) for p in range(ranks)]
    return ghosts, sends


def _wait(arr: np.ndarray, value: int, abort: np.ndarray) -> None:
    spins = 0
    while arr.min() < value:
        spins += 1
        if spins % _SPIN_YIELD == 0:
            if abort[0] != 0:
                raise SimulationError("slabs: another rank failed; this rank stops")
            os.sched_yield()


def _worker(rank, ranks, build, groups, steps, warmup, axis, precision, names, specs, queue):
    sh = None
    try:
        import taichi_shotcrete as ts

        ts.init(arch="cpu", precision=precision, threads=1)
        sim = build()
        if sim.max_bonds > 0:
            raise SettingError(
                "max_bonds", sim.max_bonds, "0 for a run over slabs (bonds need reverse communication)"
            )
        if sim.writers:
            raise SettingError("writers", len(sim.writers), "none for a run over slabs")
        for g in groups:
            sim.add_particles(g["x"], g["r"], g["material"], v=g.get("v"), w=g.get("w"))
        sh = _Shared(specs, names)
        buf = sh.arrays["buf"]
        seq, rseq, need, abort = (sh.arrays[k] for k in ("seq", "rseq", "need", "abort"))
        owner = sh.arrays["owner"]
        n = sim.state.count
        r = sim.state.r.to_numpy()[:n]
        skin = sim.skin_requested if sim.skin_requested is not None else float(r.min())
        width = 2.0 * float(r.max()) + skin
        mine = owner == rank
        own_idx = np.flatnonzero(mine).astype(np.int32)
        step_k, publish_k = _kernels()
        st = sim.state
        none = np.zeros(1, dtype=np.int32)

        def regroup(x_all, act_all):
            """This rank's ghosts, its particles others need, and its active flags."""
            ghosts, sends = ghost_sets(x_all, act_all != 0, owner, ranks, width)
            act = (act_all != 0).astype(np.int32) * mine  # own: as published; others: off ...
            act[ghosts[rank]] = 1  # ... unless a ghost here
            return ghosts[rank], sends[rank], act

        def set_active(act):
            a_full = st.active.to_numpy()
            a_full[:n] = act
            st.active.from_numpy(a_full)

        # initial ghost sets: every rank computes them from the same start
        x0, v0 = st.x.to_numpy()[:n], st.v.to_numpy()[:n]
        ghosts, sends, act = regroup(x0, np.ones(n, dtype=np.int32))
        set_active(act)
        sim.fix(np.flatnonzero(~mine))
        # the lists' drift (neighbor/grid.py) must be one for all ranks: set it from everyone's
        # velocities, as one process would compute it, instead of from this rank's particles
        inside = ~((x0 < sim.lo_host).any(1) | (x0 > sim.hi_host).any(1))
        drift = NeighborSearch.drift_of(v0, inside)
        sim.set_list_drift(drift)
        sim.prepare()
        dt = float(sim.dt[None])
        regroups = 1
        s = 0
        n_in = 0  # the first step has its ghosts already
        t_start = None
        total = warmup + steps
        while s < total:
            if s == warmup:  # the ranks move in lockstep: they start timing together
                t_start = time.perf_counter()
            b_in, b_out = s % 2, (s + 1) % 2
            flags = int(
                step_k(
                    sim,
                    ghosts if len(ghosts) else none,
                    sends if len(sends) else none,
                    buf,
                    b_in,
                    b_out,
                    n_in,
                    len(sends),
                )
            )
            if (flags & 1) == 0:
                sim._build()  # raises: a particle has more neighbour candidates than slots
            s += 1
            sim.steps += 1
            sim.time += dt
            sim.nbr.builds += flags // 4
            need[b_out, rank] = (flags // 2) & 1
            seq[rank] = s
            _wait(seq, s, abort)
            if need[b_out].any():  # someone's list is due: everyone republishes and rebuilds
                publish_k(st, own_idx, buf, b_out)
                rseq[rank] = s
                _wait(rseq, s, abort)
                x_all = buf[b_out, :n, 0:3]
                ghosts, sends, act = regroup(x_all, buf[b_out, :n, 9])
                set_active(act)
                sim.nbr.drift[None] = NeighborSearch.drift_of(buf[b_out, :n, 3:6], buf[b_out, :n, 9])
                sim.rebuild[None] = 1
                regroups += 1
            n_in = len(ghosts)
            sim._after_step()  # host checks every check_every steps (no writers, no bonds here)
        seconds = time.perf_counter() - t_start if t_start is not None else 0.0
        # final state of own particles, and the pairs this rank owns
        final = sim.state.snapshot()
        own_idx = np.flatnonzero(mine)
        for key, dst in (("x", "FX"), ("v", "FV"), ("w", "FW")):
            sh.arrays[dst][own_idx] = final[key][:n][own_idx]
        sh.arrays["FA"][own_idx] = final["active"][:n][own_idx]
        pp = _owned_overlaps(sim, mine, final)
        queue.put(
            {
                "rank": rank,
                "seconds": seconds,
                "regroups": regroups,
                "pairs": pp,
                "ghosts": int(len(ghosts)),
                "own": int(mine.sum()),
                "wall_contacts": _wall_overlaps(sim, mine),
                "builds": sim.nbr.builds,
            }
        )
    except BaseException:  # noqa: BLE001 - reported to the parent, then re-raised there
        if sh is not None and "abort" in sh.arrays:
            sh.arrays["abort"][0] = 1
        queue.put({"rank": rank, "error": traceback.format_exc()})
    finally:
        if sh is not None:
            sh.close()


def _owned_overlaps(sim, mine: np.ndarray, snap: dict) -> int:
    """Particle-particle overlaps whose owner (the list holder) is this rank's."""
    n = sim.state.count
    x, r = snap["x"][:n], snap["r"][:n]
    act = snap["active"][:n] != 0
    nn = np.minimum(sim.nbr.nbr_n.to_numpy()[:n], sim.nbr.K)
    nb = sim.nbr.nbr.to_numpy()[:n]
    count = 0
    for k in range(sim.nbr.K):
        i = np.flatnonzero(mine & act & (nn > k))
        j = nb[i, k]
        ok = act[j]
        d = np.linalg.norm(x[j] - x[i], axis=1)
        count += int(((d < r[i] + r[j]) & ok).sum())
    return count


def _wall_overlaps(sim, mine: np.ndarray) -> int:
    """Particle-wall contacts of this rank's particles: counted with the ghosts switched off."""
    n = sim.state.count
    a = sim.state.active.to_numpy()
    keep = a.copy()
    a[:n][~mine] = 0
    sim.state.active.from_numpy(a)
    _, pw_own = sim.contacts()
    sim.state.active.from_numpy(keep)
    return pw_own


def run_slabs(
    build: Callable,
    groups: list[dict],
    steps: int,
    ranks: int = 2,
    axis: int = 0,
    warmup: int = 0,
    precision: str = "f64",
    timeout: float | None = None,
) -> dict:
    """Run one simulation on ``ranks`` processes, one serial Taichi CPU runtime each.

    Args:
        build: a picklable, argument-free callable (a module-level function or a
            ``functools.partial`` of one) that returns a :class:`Simulation` with its
            materials, walls and force terms but no particles; called once in every rank.
        groups: particle batches, each a dict with ``x`` (k, 3), ``r``, ``material`` and
            optionally ``v``, ``w``; added in this order (global indices).
        steps: timed steps; ``warmup``: untimed steps before them.
        axis: the coordinate (0, 1, 2) along which the slabs are cut.

    Returns:
        dict with ``x``, ``v``, ``w``, ``active`` (final state, global order), ``seconds``
        (the slowest rank's timed steps), ``pairs`` (particle-particle overlaps),
        ``wall_contacts``, ``regroups``, ``ranks`` (per-rank figures).
    """
    if not (isinstance(ranks, int) and ranks >= 1):
        raise SettingError("ranks", ranks, "an integer >= 1")
    if axis not in (0, 1, 2):
        raise SettingError("axis", axis, "0, 1 or 2")
    if not (isinstance(steps, int) and steps >= 0) or not (isinstance(warmup, int) and warmup >= 0):
        raise SettingError("steps", (steps, warmup), "integers >= 0 (timed steps, warm-up steps)")
    if not groups:
        raise SettingError("groups", 0, "at least one batch of particles")
    xs = [np.asarray(g["x"], dtype=np.float64).reshape(-1, 3) for g in groups]
    coord = np.concatenate(xs)[:, axis]
    n = len(coord)
    if n < ranks:
        raise SettingError("ranks", ranks, f"at most the number of particles ({n})")
    specs = {
        "buf": ((2, n, _COLS), np.float64),
        "seq": ((ranks,), np.int64),
        "rseq": ((ranks,), np.int64),
        "need": ((2, ranks), np.int32),
        "abort": ((1,), np.int32),
        "owner": ((n,), np.int32),
        "FX": ((n, 3), np.float64),
        "FV": ((n, 3), np.float64),
        "FW": ((n, 3), np.float64),
        "FA": ((n,), np.int32),
    }
    sh = _Shared(specs)
    sh.arrays["owner"][:] = deal(coord, ranks)
    ctx = get_context("spawn")
    queue = ctx.Queue()
    procs = [
        ctx.Process(
            target=_worker,
            args=(p, ranks, build, groups, steps, warmup, axis, precision, sh.names(), specs, queue),
            daemon=True,
        )
        for p in range(ranks)
    ]
    results = []
    try:
        for pr in procs:
            pr.start()
        deadline = None if timeout is None else time.monotonic() + timeout
        while len(results) < ranks:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                msg = queue.get(timeout=left if left is not None else 5.0)
            except Exception:  # queue.Empty
                if deadline is not None and time.monotonic() >= deadline:
                    raise SimulationError(
                        f"slabs: no result from every rank within timeout = {timeout} s"
                    ) from None
                dead = [pr for pr in procs if pr.exitcode not in (None, 0)]
                if dead:
                    raise SimulationError(
                        f"slabs: rank process exited with code {dead[0].exitcode}"
                    ) from None
                continue
            if "error" in msg:
                sh.arrays["abort"][0] = 1
                raise SimulationError(f"slabs: rank {msg['rank']} failed:\n{msg['error']}")
            results.append(msg)
        for pr in procs:
            pr.join(timeout=30)
        results.sort(key=lambda d: d["rank"])
        out = {
            "x": sh.arrays["FX"].copy(),
            "v": sh.arrays["FV"].copy(),
            "w": sh.arrays["FW"].copy(),
            "active": sh.arrays["FA"].copy(),
            "owner": sh.arrays["owner"].copy(),
            "seconds": max(d["seconds"] for d in results),
            "pairs": sum(d["pairs"] for d in results),
            "wall_contacts": sum(d["wall_contacts"] for d in results),
            "regroups": results[0]["regroups"],
            "ranks": results,
        }
        return out
    finally:
        sh.arrays["abort"][0] = 1 if len(results) < ranks else 0
        for pr in procs:
            if pr.is_alive():
                pr.join(timeout=5)
            if pr.is_alive():
                pr.terminate()
        sh.close(unlink=True)
