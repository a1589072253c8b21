"""Live view of a spray with Taichi's GGUI (``ti.ui.Window``, ``scene.particles``).

With a display (``DISPLAY`` or ``WAYLAND_DISPLAY`` set) the window follows the simulation,
redrawn at every chunk of the run loop; closing it stops the view, not the run.  Without
one, the same view is rendered off screen (``ti.ui.Window(..., show_window=False)``) and
saved as ``view_NNNN.png`` every ``every_s`` of simulated time (``window.save_image``).
GGUI needs Vulkan: on Debian ``libvulkan1`` and ``mesa-vulkan-drivers`` (lavapipe, a CPU
Vulkan driver) are enough, with the Taichi runtime on the CPU.  If the window cannot be
created, the off-screen frames are drawn with pyvista instead (``render.render_arrays``),
and the reason is logged once.

The view reads whole-array snapshots and never changes the simulation's state.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from .vtk import STATE_NAMES

# colours of the states (RGB 0..1): in nozzle grey, in flight blue, stuck green, rebounded red
STATE_RGB = np.array([[0.55, 0.55, 0.55], [0.12, 0.47, 0.71], [0.17, 0.63, 0.17], [0.84, 0.15, 0.16]])


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class LiveView:
    """A GGUI side view of the jet, the nozzle and the target wall, coloured by state.

    Args:
        sim: the running simulation.
        info: the scene's geometry (``SprayScene.output_info``: ``x_pipe_m``,
            ``spray_distance_m``, ``wall_normal``, ``speed_m_s``).
        folder: where off-screen frames go (``view_NNNN.png``).
        states_of: ``states_of(snapshot)`` -> each particle's state code (``STATE_NAMES``).
        every_s: simulated seconds between saved off-screen frames.
        show: open a window; ``None``: when a display exists.
        res: window size in pixels.
    """

    def __init__(
        self,
        sim,
        info: dict,
        folder: str | os.PathLike,
        states_of,
        every_s: float = 0.005,
        show: bool | None = None,
        res: tuple[int, int] = (960, 540),
    ) -> None:
        self.sim = sim
        self.info = dict(info)
        self.states_of = states_of
        self.folder = Path(folder)
        self.every = float(every_s)
        self.show = has_display() if show is None else bool(show)
        self.res = res
        self.next_time = sim.time
        self.saved: list[str] = []
        self.window = None
        self.backend = None
        self.closed = False

    def _open(self) -> None:
        import taichi as ti

        cap = self.sim.state.capacity
        # Dear ImGui (inside GGUI) writes imgui.ini into the working folder when the window is
        # destroyed; close() removes it unless it was there before
        self.ini_existed = os.path.exists("imgui.ini")
        try:
            self.window = ti.ui.Window("shotcrete spray", self.res, show_window=self.show, vsync=False)
            self.canvas = self.window.get_canvas()
            self.gscene = self.window.get_scene()
            self.camera = ti.ui.Camera()
            self.pos = ti.Vector.field(3, ti.f32, cap)
            self.col = ti.Vector.field(3, ti.f32, cap)
            self.rad = ti.field(ti.f32, cap)
            self._wall_fields()
            self.backend = "ggui"
        except Exception as e:  # noqa: BLE001 - no Vulkan device (any error): fall back to pyvista
            self.window = None
            self.show = False
            self.backend = "pyvista"
            print(
                f"shotcrete: live view: GGUI unavailable ({type(e).__name__}: {e}); "
                "saving pyvista frames instead",
                file=sys.stderr,
                flush=True,
            )

    def _wall_fields(self) -> None:
        import taichi as ti

        from .vtk import walls_mesh

        m = walls_mesh(self.sim)
        pts = m.points.astype(np.float32)
        tri = m.cells[0].data.astype(np.int32).reshape(-1)
        self.wv = ti.Vector.field(3, ti.f32, max(len(pts), 1))
        self.wn = ti.Vector.field(3, ti.f32, max(len(pts), 1))
        self.wi = ti.field(ti.i32, max(len(tri), 1))
        if len(pts):
            # vertex normals here (GGUI would compile its own f64 normals kernel otherwise)
            t3 = tri.reshape(-1, 3)
            fn = np.cross(pts[t3[:, 1]] - pts[t3[:, 0]], pts[t3[:, 2]] - pts[t3[:, 0]])
            vn = np.zeros_like(pts)
            for c in range(3):
                np.add.at(vn, t3[:, c], fn)
            vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-30)
            self.wv.from_numpy(pts)
            self.wn.from_numpy(vn.astype(np.float32))
            self.wi.from_numpy(tri)
        self.n_wall_idx = len(tri)

    def _set_camera(self) -> None:
        x0, x1 = float(self.info["x_pipe_m"]), float(self.info["spray_distance_m"])
        xc = 0.5 * (x0 + x1)
        span = x1 - x0
        # far and narrow (10 deg): nearly a parallel projection, the target wall seen edge-on
        self.camera.position(xc, -4.0 * span, 0.0)
        self.camera.lookat(xc, 0.0, 0.0)
        self.camera.up(0.0, 0.0, 1.0)
        self.camera.fov(10)
        self.gscene.set_camera(self.camera)

    def update(self, force: bool = False) -> str | None:
        """Redraw (window) and save a frame when due (off screen); returns the saved path."""
        if self.closed:
            return None
        sim = self.sim
        due = force or sim.time >= self.next_time - 1e-12
        if not (self.show or due):
            return None
        if self.backend is None:
            self._open()
        snap = sim.state.snapshot()
        state = self.states_of(snap)
        path = None
        if due:
            self.folder.mkdir(parents=True, exist_ok=True)
            path = str(self.folder / f"view_{len(self.saved):04d}.png")
        if self.backend == "ggui":
            if self.show and not self.window.running:
                self.closed = True  # the user closed the window: the run goes on
                return None
            if not self.saved and not getattr(self, "drawn", False):
                # GGUI compiles its own f32 kernels at the first draw; in an f64 runtime each
                # prints a "may lose precision" warning that says nothing about this run
                import taichi as ti

                ti.set_logging_level(ti.ERROR)
                try:
                    self._draw_ggui(snap, state)
                finally:
                    ti.set_logging_level(ti.INFO)
                self.drawn = True
            else:
                self._draw_ggui(snap, state)
            if path:
                self.window.save_image(path)
            if self.show:
                self.window.show()
        elif path:
            from .render import render_arrays

            render_arrays(snap, state, sim, self.info, path, time_s=sim.time, size=self.res)
        if path:
            self.saved.append(path)
            self.next_time = sim.time + self.every if self.every > 0 else sim.time
        return path

    def _draw_ggui(self, snap: dict, state: np.ndarray) -> None:
        act = np.flatnonzero(snap["active"] != 0)
        cap = self.sim.state.capacity
        pos = np.zeros((cap, 3), np.float32)
        col = np.zeros((cap, 3), np.float32)
        rad = np.zeros(cap, np.float32)
        pos[: len(act)] = snap["x"][act]
        col[: len(act)] = STATE_RGB[state[act]]
        rad[: len(act)] = snap["r"][act]
        self.pos.from_numpy(pos)
        self.col.from_numpy(col)
        self.rad.from_numpy(rad)
        self._set_camera()
        self.gscene.ambient_light((0.6, 0.6, 0.6))
        self.gscene.point_light(pos=(0.0, -3.0, 2.0), color=(0.7, 0.7, 0.7))
        if len(act):
            self.gscene.particles(
                self.pos,
                radius=float(snap["r"].max()),
                per_vertex_color=self.col,
                per_vertex_radius=self.rad,
                index_count=len(act),
            )
        if self.n_wall_idx:
            self.gscene.mesh(
                self.wv,
                self.wi,
                normals=self.wn,
                color=(0.75, 0.75, 0.78),
                two_sided=True,
                index_count=self.n_wall_idx,
            )
        self.canvas.set_background_color((1.0, 1.0, 1.0))
        self.canvas.scene(self.gscene)
        g = self.window.get_gui()
        with g.sub_window("time", 0.01, 0.01, 0.55, 0.12) as w:
            w.text(f"t = {self.sim.time * 1e3:.1f} ms")
            w.text("  ".join(f"{k}: {n}" for k, n in zip(STATE_NAMES, np.bincount(state[act], minlength=4))))

    def close(self) -> None:
        if self.window is not None:
            self.window.destroy()
            self.window = None
            if not self.ini_existed and os.path.exists("imgui.ini"):
                os.remove("imgui.ini")
        self.closed = True
