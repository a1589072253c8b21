"""The bond store's host side: installing bonds (PFC ``bond gap``), the slot check, counts, the
anchored set and the export of every slot in use.  A mixin of
:class:`~taichi_shotcrete.contact.bonds.BondStore` (``contact/bonds.py`` holds its fields,
formation and the bond loop)."""

import numpy as np
import taichi as ti

from ..errors import SimulationError
from .parallel_bond import BROKEN_GAP, BROKEN_SHEAR, BROKEN_TENSION, INTACT


class BondHost:
    """Installation, capacity check, counts, anchored set and export of a ``BondStore``."""

    @ti.kernel
    def _install(self, nbr: ti.template(), gmin: ti.f64, gmax: ti.f64):
        st = self.state
        for i in range(st.n_used[None]):
            if st.active[i] != 0:
                ai = st.mat[i]
                for k in range(nbr.nbr_n[i]):
                    j = nbr.nbr[i, k]
                    if st.active[j] != 0 and self.on[ai, st.mat[j]] != 0:
                        gap = (st.x[j] - st.x[i]).norm() - st.r[i] - st.r[j]
                        if gmin <= gap and gap <= gmax:
                            self.form(i, j, 1.0)
                for w in range(self.walls.count[None]):
                    if self.on[ai, self.walls.mat[w]] != 0:
                        sd, n, q = self.walls.surface(w, st.x[i])
                        gap = sd - st.r[i]
                        if gmin <= gap and gap <= gmax:
                            self.form(i, -(w + 1), 1.0)

    def install(self, nbr, gap_min: float, gap_max: float) -> int:
        """Bond every pair (and particle-wall contact) whose materials bond and whose gap lies
        in [gap_min, gap_max] [m] now, from the Verlet lists ``nbr``; returns the bonds formed."""
        before = int(self.formed[None])
        self._install(nbr, max(gap_min, -1e30), gap_max)
        return int(self.formed[None]) - before

    def check_capacity(self, steps: int) -> None:
        """Raise, naming ``max_bonds``, when a particle needed more slots than there are."""
        need = int(self.need[None])
        if need > self.max_bonds:
            raise SimulationError(
                f"step {steps}: particle {int(self.worst[None])} needs {need} bond slots but "
                f"setting 'max_bonds' = {self.max_bonds}; raise it to at least {need}"
            )

    @ti.kernel
    def _count_intact(self) -> ti.i32:
        self.intact[None] = 0
        for i in range(self.state.n_used[None]):
            for s in range(self.n_used[i]):
                if self.status[i, s] == INTACT:
                    self.intact[None] += 1
        return self.intact[None]

    def counts(self) -> dict[str, int]:
        """Bonds formed so far, intact now, and broken in tension / shear / beyond the maximum
        gap so far (``broken_gap`` only where bounds are compiled in)."""
        out = {
            "formed": int(self.formed[None]),
            "intact": int(self._count_intact()),
            "broken_tension": int(self.broken[BROKEN_TENSION]),
            "broken_shear": int(self.broken[BROKEN_SHEAR]),
        }
        if self.bounded:
            out["broken_gap"] = int(self.broken[BROKEN_GAP])
        return out

    def refresh_anchored(self, n: int) -> int:
        """Anchored = joined to a wall through intact bonds (a breadth-first walk over the
        first ``n`` particles' bonds); writes ``ParticleState.anchored`` and returns how many."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        b = self.export(n, forces=False)
        intact = b["state"] == INTACT
        own, par = b["owner"][intact], b["partner"][intact]
        pp = par >= 0
        wall = n  # one node for all walls
        rows = np.concatenate([own[pp], own[~pp]])
        cols = np.concatenate([par[pp], np.full(int((~pp).sum()), wall)])
        g = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n + 1, n + 1))
        _, label = connected_components(g, directed=False)
        anchored = (label[:n] == label[wall]).astype(np.int32)
        full = self.state.anchored.to_numpy()
        full[:n] = anchored
        self.state.anchored.from_numpy(full)
        return int(anchored.sum())

    def export(self, n: int, forces: bool = True) -> dict[str, np.ndarray]:
        """Every slot in use among the first ``n`` particles (``Simulation.bonds``), owner by
        owner and slot by slot; ``forces=False``: only the owner, partner and state (what the
        anchored walk reads every chunk)."""
        cnt = self.n_used.to_numpy()[:n]
        used = np.arange(self.partner.shape[1])[None, :] < cnt[:, None]  # (n, slots)
        own = np.nonzero(used)[0]
        out = {
            "owner": own,
            "partner": self.partner.to_numpy()[:n][used],
            "state": self.status.to_numpy()[:n][used],
        }
        if not forces:
            return out
        out["fn"] = self.fn.to_numpy()[:n][used]
        out["fs"] = self.fs.to_numpy()[:n][used]
        out["mt"] = self.mt.to_numpy()[:n][used]
        out["mb"] = self.mb.to_numpy()[:n][used]
        if self.maturing:
            out["grown"] = self.grown.to_numpy()[:n][used]
        return out
