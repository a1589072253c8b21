"""Dense-grid neighbour search (counting sort, no per-cell capacity) with Verlet lists.

How it works
------------
* **Counting sort, no per-cell capacity.**  Every active particle is binned into a dense grid
  over the domain: count per cell (atomic), one range of the sorted array per occupied cell,
  scatter.  Nothing can overflow a cell, so nothing is written into a neighbouring cell
  silently.  Instead of a prefix scan over all cells (``ti.algorithms.PrefixSumExecutor``
  does not run on the CPU backend, and a scan over millions of empty cells is wasted), each
  occupied cell takes its range with one atomic add, and a build clears only the cells the
  previous one filled: O(particles) per build whatever the domain's size.
* **Verlet lists with a skin.**  Candidate pairs closer than R_i + R_j + skin are stored per
  owner in fixed slots (``max_neighbors``, checked).  The lists are rebuilt when any particle
  has moved more than skin/2 *relative to a common drift* c t since the last build, so no pair
  can come into contact unseen: a pair's distance changes by at most
  |dx_i - dx_j| <= |dx_i - c t| + |dx_j - c t| < skin, whatever c is, as long as it is the same
  for every particle.  c is the midrange of the velocities at the build (per component), which
  makes a jet that flies as a whole keep its lists: at 20 m/s and a 2 mm skin an absolute test
  would rebuild every 1 mm of flight.  Walls are not listed (every particle is tested against
  every wall each step), so the drift does not concern them.
* **Owner rule.**  The smaller particle owns the pair (equal radii: the lower index).  The
  owner keeps the pair's history (shear force, tag) and adds the force to its partner with
  an atomic.  Owning by the smaller particle bounds the slots an owner needs even when one
  aggregate touches hundreds of mortar balls.
* **Two levels for polydisperse sets (radius ratio up to ~12).**  A single grid sized for the
  largest sphere would put thousands of mortar balls in one cell.  Instead particles with
  R <= r_split = min(R_max, split_ratio R_min) go into a fine grid (cell >= 2 r_split + skin),
  and the larger ones into a coarse grid (cell >= 2 R_max + skin).  Small-small pairs come
  from the fine grid's 27-cell stencil; large-large pairs from the coarse grid's stencil; a
  large particle finds its small partners by scanning the box of fine cells within
  R_L + r_split + skin of its centre.  Every pair closer than R_i + R_j + skin is found
  exactly once (tested against brute force at radius ratio 12).
* History moves with the pair when lists are rebuilt (matched by partner index).
"""

import math

import numpy as np
import taichi as ti

from ..errors import SettingError

MAX_CELLS = 60_000_000


@ti.data_oriented
class DenseGrid:
    """One level of the dense grid: cells of edge ``h`` over [lo, lo + dims * h).

    The cell arrays are dense, but no pass ever walks all cells: a build clears only the
    cells the previous build filled, and gives each occupied cell its range of the sorted
    array with one atomic add per cell (the ranges' order does not matter), so a build costs
    O(particles) even for a domain of millions of cells.
    """

    def __init__(self, lo, hi, h: float, capacity: int, real) -> None:
        lo = np.asarray(lo, float)
        hi = np.asarray(hi, float)
        dims = np.maximum(np.ceil((hi - lo) / h).astype(np.int64), 1)
        n_cells = int(np.prod(dims))
        if n_cells > MAX_CELLS:
            raise SettingError(
                "domain",
                (tuple(lo), tuple(hi)),
                f"a box of at most {MAX_CELLS:.0e} grid cells of edge {h:.3g} m "
                f"(this one needs {n_cells:.3g}); shrink the domain or raise skin",
            )
        self.dims_host = dims
        self.n_cells = n_cells
        self.h_host = float(h)
        self.lo = ti.Vector.field(3, real, ())
        self.h = ti.field(real, ())
        self.dims = ti.Vector.field(3, ti.i32, ())
        self._values = (np.asarray(lo, dtype=float), float(h), dims.astype(np.int32))
        # the cell arrays are allocated in powers of two: grids of different domains (spray
        # distances) then share field shapes and compiled kernels; cells past n_cells are never read
        n_alloc = min(1 << max(n_cells - 1, 1).bit_length(), max(n_cells, MAX_CELLS))
        self.count = ti.field(ti.i32, n_alloc)
        self.start = ti.field(ti.i32, n_alloc)
        self.total = ti.field(ti.i32, ())
        self.sorted = ti.field(ti.i32, capacity)
        self.cell_of = ti.field(ti.i32, capacity)
        self.slot_of = ti.field(ti.i32, capacity)
        self.binned = ti.field(ti.i32, capacity)  # 1 if binned by the last build

    def write_values(self) -> None:
        """Write the grid's origin, cell edge and dimensions.  Called by the owner once all
        its fields are declared: a write from Python materialises the fields declared so far
        as one Taichi SNode tree, and taichi 1.7 crashes (a segmentation fault) past 512 trees
        in a process, so fields and writes are not interleaved."""
        lo, h, dims = self._values
        self.lo[None] = lo
        self.h[None] = h
        self.dims[None] = dims

    @ti.func
    def cell3(self, p):
        c = ti.cast(ti.floor((p - self.lo[None]) / self.h[None]), ti.i32)
        d = self.dims[None]
        return ti.max(ti.min(c, d - 1), 0)

    @ti.func
    def flat(self, c):
        d = self.dims[None]
        return (c[0] * d[1] + c[1]) * d[2] + c[2]


@ti.data_oriented
class NeighborSearch:
    """Verlet neighbour lists of a :class:`~taichi_shotcrete.state.ParticleState`.

    Args:
        state: the particles.
        lo, hi: the domain box [m]; particles outside it are removed by the integrator.
        r_min, r_max: radius range the grid is sized for [m].
        skin: Verlet skin [m].
        max_neighbors: slots per owner (checked; the error names this setting).
        split_ratio: particles with R > split_ratio * r_min go to the coarse level.
    """

    def __init__(
        self,
        state,
        lo,
        hi,
        r_min,
        r_max,
        skin,
        max_neighbors,
        split_ratio,
        real,
        serial: bool = False,
        plastic: bool = False,
    ) -> None:
        if not (max_neighbors >= 1):
            raise SettingError("max_neighbors", max_neighbors, "an integer >= 1")
        if not (skin > 0 and math.isfinite(skin)):
            raise SettingError("skin", skin, "a finite value > 0 [m]")
        if not (split_ratio >= 1.0):
            raise SettingError("split_ratio", split_ratio, "a value >= 1")
        self.state = state
        self.serial = serial  # build in the calling thread (small sets: no thread-pool launches)
        n = state.capacity
        self.K = int(max_neighbors)
        self.r_min = float(r_min)
        self.r_max = float(r_max)
        self.r_split = min(self.r_max, split_ratio * self.r_min)
        self.two_level = self.r_max > self.r_split * (1 + 1e-12)
        self.skin_host = float(skin)
        self.skin = ti.field(real, ())
        self.r_split_f = ti.field(real, ())
        self.fine = DenseGrid(lo, hi, 2 * self.r_split + skin, n, real)
        self.coarse = DenseGrid(lo, hi, 2 * self.r_max + skin, n, real) if self.two_level else None
        self.nbr = ti.field(ti.i32, (n, self.K))
        self.nbr_n = ti.field(ti.i32, n)
        self.hist = ti.Vector.field(3, real, (n, self.K))
        self.tag = ti.field(ti.i32, (n, self.K))
        self.nbr2 = ti.field(ti.i32, (n, self.K))
        self.nbr_n2 = ti.field(ti.i32, n)
        self.hist2 = ti.Vector.field(3, real, (n, self.K))
        self.tag2 = ti.field(ti.i32, (n, self.K))
        # the plastic spring's overlap per slot (contact/plastic.py), carried like the shear history
        self.plastic = bool(plastic)
        self.histp = ti.field(real, (n, self.K)) if self.plastic else None
        self.histp2 = ti.field(real, (n, self.K)) if self.plastic else None
        self.x_build = ti.Vector.field(3, real, n)
        # the reference the travel since the build is measured from moves with ``drift``:
        # x_build + drift * tau, tau the time since the build (advanced by the integrator)
        self.drift = ti.Vector.field(3, real, ())
        self.tau = ti.field(real, ())
        self.v_lo = ti.Vector.field(3, real, ())
        self.v_hi = ti.Vector.field(3, real, ())
        self.drift_auto = ti.field(ti.i32, ())  # 0: the caller sets drift (slabs.py)
        self.max_needed = ti.field(ti.i32, ())
        self.worst = ti.field(ti.i32, ())
        self.builds = 0
        # the values, once every field is declared (DenseGrid.write_values says why)
        self.skin[None] = skin
        self.r_split_f[None] = self.r_split * (1 + 1e-12)
        self.fine.write_values()
        if self.coarse is not None:
            self.coarse.write_values()
        self.drift_auto[None] = 1
        self.tag.fill(-1)
        self.tag2.fill(-1)

    @staticmethod
    def drift_of(v: np.ndarray, active: np.ndarray) -> np.ndarray:
        """The drift a build takes (midrange of the active particles' velocities), in numpy:
        the same arithmetic as the kernel, for callers that set it themselves."""
        a = np.asarray(active) != 0
        if not a.any():
            return np.zeros(3)
        va = np.asarray(v, dtype=np.float64)[a]
        return 0.5 * (va.min(axis=0) + va.max(axis=0))

    # ------------------------------------------------------------------ build
    def build(self) -> tuple[int, int]:
        """Rebuild the lists.

        Returns:
            (most slots any owner needed, that owner); the caller raises if the first
            exceeds ``max_neighbors`` (the lists are then incomplete).
        """
        self._bin(self.fine, 0)
        self._scatter(self.fine, 0)
        if self.coarse is not None:
            self._bin(self.coarse, 1)
            self._scatter(self.coarse, 1)
            self._search_two_level(self.coarse)
        else:
            self._search_one_level()
        self._carry_history()
        self.builds += 1
        return int(self.max_needed[None]), int(self.worst[None])

    @ti.func
    def build_body(self):
        """The whole build of :meth:`build` as one function, for a kernel that steps many
        times in one launch (``Simulation`` in serial mode)."""
        self._bin_body(self.fine, 0)
        self._scatter_body(self.fine, 0)
        if ti.static(self.two_level):
            self._bin_body(self.coarse, 1)
            self._scatter_body(self.coarse, 1)
            self._search_two_level_body(self.coarse)
        else:
            self._search_one_level_body()
        self._carry_history_body()

    @ti.func
    def is_large(self, i):
        return self.state.r[i] > self.r_split_f[None]

    @ti.kernel
    def _bin(self, g: ti.template(), level: ti.i32):
        if ti.static(self.serial):
            if self.state.n_used[None] >= 0:  # below top level: runs in the calling thread
                self._bin_body(g, level)
        else:
            self._bin_body(g, level)

    @ti.func
    def _bin_body(self, g: ti.template(), level):
        """Clear the cells the last build filled, then count particles per cell."""
        for i in range(self.state.capacity):
            if g.binned[i] != 0:
                g.count[g.cell_of[i]] = 0
                g.binned[i] = 0
        g.total[None] = 0
        for i in range(self.state.n_used[None]):
            if self.state.active[i] != 0 and ti.cast(self.is_large(i), ti.i32) == level:
                c = g.flat(g.cell3(self.state.x[i]))
                g.cell_of[i] = c
                g.binned[i] = 1
                g.slot_of[i] = ti.atomic_add(g.count[c], 1)

    @ti.kernel
    def _scatter(self, g: ti.template(), level: ti.i32):
        if ti.static(self.serial):
            if self.state.n_used[None] >= 0:  # below top level: runs in the calling thread
                self._scatter_body(g, level)
        else:
            self._scatter_body(g, level)

    @ti.func
    def _scatter_body(self, g: ti.template(), level):
        """Give each occupied cell a range of the sorted array, then place the particles."""
        for i in range(self.state.n_used[None]):
            if g.binned[i] != 0 and g.slot_of[i] == 0:
                c = g.cell_of[i]
                g.start[c] = ti.atomic_add(g.total[None], g.count[c])
        for i in range(self.state.n_used[None]):
            if g.binned[i] != 0:
                c = g.cell_of[i]
                g.sorted[g.start[c] + g.slot_of[i]] = i

    @ti.func
    def owns(self, i, j):
        ri = self.state.r[i]
        rj = self.state.r[j]
        return (ri < rj) or (ri == rj and i < j)

    @ti.func
    def close(self, i, j):
        d = self.state.x[j] - self.state.x[i]
        reach = self.state.r[i] + self.state.r[j] + self.skin[None]
        return d.norm_sqr() < reach * reach

    @ti.func
    def push_own(self, i, j):
        s = self.nbr_n2[i]
        if s < self.K:
            self.nbr2[i, s] = j
        self.nbr_n2[i] = s + 1

    @ti.func
    def push_atomic(self, i, j):
        s = ti.atomic_add(self.nbr_n2[i], 1)
        if s < self.K:
            self.nbr2[i, s] = j

    @ti.func
    def stencil(self, g: ti.template(), i):
        """Own pairs of particle i with members of grid g in the 27 cells around it."""
        c0 = g.cell3(self.state.x[i])
        d = g.dims[None]
        for oi, oj, ok in ti.ndrange((-1, 2), (-1, 2), (-1, 2)):
            c = c0 + ti.Vector([oi, oj, ok])
            if (c >= 0).all() and (c < d).all():
                fc = g.flat(c)
                cnt = g.count[fc]
                s = g.start[fc]
                for q in range(s, s + cnt):
                    j = g.sorted[q]
                    if j != i and self.owns(i, j) and self.close(i, j):
                        self.push_own(i, j)

    @ti.kernel
    def _search_one_level(self):
        if ti.static(self.serial):
            if self.state.n_used[None] >= 0:  # below top level: runs in the calling thread
                self._search_one_level_body()
        else:
            self._search_one_level_body()

    @ti.func
    def _search_one_level_body(self):
        self.max_needed[None] = 0
        for i in range(self.state.n_used[None]):
            self.nbr_n2[i] = 0
        for i in range(self.state.n_used[None]):
            if self.state.active[i] != 0:
                self.stencil(self.fine, i)
        self._finish()

    @ti.kernel
    def _search_two_level(self, coarse: ti.template()):
        if ti.static(self.serial):
            if self.state.n_used[None] >= 0:  # below top level: runs in the calling thread
                self._search_two_level_body(coarse)
        else:
            self._search_two_level_body(coarse)

    @ti.func
    def _search_two_level_body(self, coarse: ti.template()):
        self.max_needed[None] = 0
        for i in range(self.state.n_used[None]):
            self.nbr_n2[i] = 0
        # small-small: each small particle appends to its own list (no atomics)
        for i in range(self.state.n_used[None]):
            if self.state.active[i] != 0 and not self.is_large(i):
                self.stencil(self.fine, i)
        # large-large (own list) and large-small (small partner owns: atomic append)
        for i in range(self.state.n_used[None]):
            if self.state.active[i] != 0 and self.is_large(i):
                self.stencil(coarse, i)
                reach = self.state.r[i] + self.r_split_f[None] + self.skin[None]
                lo = self.fine.cell3(self.state.x[i] - reach)
                hi = self.fine.cell3(self.state.x[i] + reach)
                for a in range(lo[0], hi[0] + 1):
                    for b in range(lo[1], hi[1] + 1):
                        for c in range(lo[2], hi[2] + 1):
                            fc = self.fine.flat(ti.Vector([a, b, c]))
                            cnt = self.fine.count[fc]
                            s = self.fine.start[fc]
                            for q in range(s, s + cnt):
                                j = self.fine.sorted[q]
                                if self.close(i, j):
                                    self.push_atomic(j, i)
        self._finish()

    @ti.func
    def _finish(self):
        big = 1e30
        self.v_lo[None] = ti.Vector([big, big, big])
        self.v_hi[None] = ti.Vector([-big, -big, -big])
        for i in range(self.state.n_used[None]):
            ti.atomic_max(self.max_needed[None], self.nbr_n2[i])
            if self.state.active[i] != 0:
                for c in ti.static(range(3)):
                    ti.atomic_min(self.v_lo[None][c], self.state.v[i][c])
                    ti.atomic_max(self.v_hi[None][c], self.state.v[i][c])
        for i in range(self.state.n_used[None]):
            if self.nbr_n2[i] == self.max_needed[None]:
                self.worst[None] = i
            self.x_build[i] = self.state.x[i]
        self.tau[None] = 0.0
        if self.drift_auto[None] != 0:
            if self.v_lo[None][0] <= self.v_hi[None][0]:
                self.drift[None] = 0.5 * (self.v_lo[None] + self.v_hi[None])
            else:
                self.drift[None] = ti.Vector([0.0, 0.0, 0.0])

    @ti.kernel
    def _carry_history(self):
        if ti.static(self.serial):
            if self.state.n_used[None] >= 0:  # below top level: runs in the calling thread
                self._carry_history_body()
        else:
            self._carry_history_body()

    @ti.func
    def _carry_history_body(self):
        zero = ti.Vector([0.0, 0.0, 0.0])
        for i in range(self.state.n_used[None]):
            n_new = ti.min(self.nbr_n2[i], self.K)
            n_old = ti.min(self.nbr_n[i], self.K)
            for k in range(n_new):
                j = self.nbr2[i, k]
                h = zero
                t = -1
                hp = 0.0
                for q in range(n_old):
                    if self.nbr[i, q] == j:
                        h = self.hist[i, q]
                        t = self.tag[i, q]
                        if ti.static(self.plastic):
                            hp = self.histp[i, q]
                        break
                self.hist2[i, k] = h
                self.tag2[i, k] = t
                if ti.static(self.plastic):
                    self.histp2[i, k] = hp
        for i in range(self.state.n_used[None]):
            n_new = ti.min(self.nbr_n2[i], self.K)
            self.nbr_n[i] = n_new
            for k in range(n_new):
                self.nbr[i, k] = self.nbr2[i, k]
                self.hist[i, k] = self.hist2[i, k]
                self.tag[i, k] = self.tag2[i, k]
                if ti.static(self.plastic):
                    self.histp[i, k] = self.histp2[i, k]

    # ------------------------------------------------------------------ host
    def pairs(self) -> np.ndarray:
        """All listed candidate pairs as a sorted (P, 2) array of (min, max) indices."""
        n = self.state.count
        cnt = np.minimum(self.nbr_n.to_numpy()[:n], self.K)
        nb = self.nbr.to_numpy()[:n]
        mask = np.arange(self.K)[None, :] < cnt[:, None]
        a = np.stack([np.repeat(np.arange(n), cnt), nb[mask]], axis=1).astype(np.int64)
        if not len(a):
            return np.zeros((0, 2), dtype=np.int64)
        a = np.sort(a, axis=1)
        return a[np.lexsort((a[:, 1], a[:, 0]))]
