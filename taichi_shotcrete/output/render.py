"""Off-screen pictures and movies of a finished run's VTU series (pyvista, no display).

``render_run(RUN_DIR)`` reads ``RUN_DIR/vtu/spray.pvd`` and writes, per frame,

* ``RUN_DIR/render/side_NNNN.png``: the jet from the side (looking along +y, z up), nozzle
  and wall in grey, parallel projection over the whole path from the pipe to the wall;
* ``RUN_DIR/render/front_NNNN.png``: the build-up on the wall, seen from the nozzle along the
  wall's normal, only particles within ``front_depth_m`` of the wall;

and with ``movie=True`` ``RUN_DIR/render/spray.mp4`` (side and front side by side, imageio
with its ffmpeg plugin).  Particles are spheres of their radius, coloured by ``state``
(grey in nozzle, blue in flight, green stuck, red rebounded) or by ``speed`` (fixed range
0..1.1 x the jet speed); the camera and colour range are the same on every frame and the
simulated time is written on each.

pyvista renders off screen through EGL or OSMesa when no X server is present
(``PYVISTA_OFF_SCREEN=true``, set here when there is no display).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from ..errors import SettingError
from .vtk import PVD_NAME, SCENE_NAME, STATE_NAMES, WALLS_NAME, read_pvd

COLOR_BY = ("state", "speed")
STATE_HEX = ["#8c8c8c", "#1f77b4", "#2ca02c", "#d62728"]
SIDE_SIZE = (960, 480)
FRONT_SIZE = (480, 480)


def _pv():
    os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
    import pyvista as pv

    pv.OFF_SCREEN = True
    return pv


class _Views:
    """Two fixed-camera plotters (side and front) reused for every frame."""

    def __init__(
        self,
        info: dict,
        walls,
        color_by: str = "state",
        front_half_m: float = 0.25,
        front_depth_m: float = 0.08,
        side_size=SIDE_SIZE,
        front_size=FRONT_SIZE,
    ) -> None:
        if color_by not in COLOR_BY:
            raise SettingError("--color-by", color_by, " or ".join(COLOR_BY))
        pv = _pv()
        from matplotlib.colors import ListedColormap

        self.pv = pv
        self.info = info
        self.color_by = color_by
        self.front_depth = front_depth_m
        self.sphere = pv.Sphere(radius=1.0, theta_resolution=12, phi_resolution=8)
        if color_by == "state":
            self.cmap, self.clim = ListedColormap(STATE_HEX), (-0.5, 3.5)
        else:
            self.cmap, self.clim = "viridis", (0.0, 1.1 * info["speed_m_s"])
        D = info["spray_distance_m"]
        self.n = np.asarray(info["wall_normal"], float)
        # the wall's point (a scene.json written before it was stored: on the axis at D)
        self.p0 = np.asarray(info.get("wall_point_m", [D, 0.0, 0.0]), float)
        # side view: everything from the pipe's back plate to the wall
        self.side = pv.Plotter(off_screen=True, window_size=list(side_size))
        self.side.set_background("white")
        self.side.add_mesh(walls, color="#b0b0b8", opacity=0.5)
        target = walls.extract_cells(np.flatnonzero(walls.cell_data["wall"] == walls.cell_data["wall"].max()))
        self.side.add_mesh(target, style="wireframe", line_width=3, color="#404040")  # seen edge-on
        x0, x1 = info["x_pipe_m"] - 0.02, D + 0.05
        xc = 0.5 * (x0 + x1)
        half_w = 0.5 * (x1 - x0)
        aspect = side_size[0] / side_size[1]
        self.side.camera.position = (xc, -10.0, 0.0)
        self.side.camera.focal_point = (xc, 0.0, 0.0)
        self.side.camera.up = (0.0, 0.0, 1.0)
        self.side.enable_parallel_projection()
        self.side.camera.parallel_scale = half_w / aspect
        self.side.camera.clipping_range = (1.0, 20.0)
        # front view: from the nozzle's side, along the wall normal
        self.front = pv.Plotter(off_screen=True, window_size=list(front_size))
        self.front.set_background("white")
        self.front.add_mesh(target, color="#d8d8dc")
        self.front.camera.position = tuple(self.p0 + 10.0 * self.n)
        self.front.camera.focal_point = tuple(self.p0)
        self.front.camera.up = (0.0, 0.0, 1.0)
        self.front.enable_parallel_projection()
        self.front.camera.parallel_scale = front_half_m
        self.front.camera.clipping_range = (1.0, 20.0)
        legend = (
            "  ".join(f"{c}: {s}" for c, s in zip(("grey", "blue", "green", "red"), STATE_NAMES))
            if color_by == "state"
            else f"speed 0..{self.clim[1]:.0f} m/s (viridis)"
        )
        self.side.add_text(legend, position="lower_left", font_size=9, color="black", name="legend")
        self.front.add_text("front view of the deposit", position="lower_left", font_size=9, color="black")
        for p in (self.side, self.front):
            p.show(auto_close=False, interactive=False)

    def _glyphs(self, pts, radius, state, speed):
        pd = self.pv.PolyData(np.asarray(pts, float))
        pd["radius"] = np.asarray(radius, float)
        pd["scalar"] = np.asarray(state if self.color_by == "state" else speed, float)
        return pd.glyph(scale="radius", geom=self.sphere, orient=False)

    def draw(self, pts, radius, state, speed, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Both views of one frame as RGB arrays (side, front)."""
        text = f"t = {time_s * 1e3:.1f} ms"
        pts = np.asarray(pts, float).reshape(-1, 3)
        near = (pts - self.p0) @ self.n < self.front_depth
        images = []
        for plot, sel in ((self.side, np.ones(len(pts), bool)), (self.front, near)):
            if sel.any():
                g = self._glyphs(
                    pts[sel], np.asarray(radius)[sel], np.asarray(state)[sel], np.asarray(speed)[sel]
                )
                plot.add_mesh(
                    g,
                    scalars="scalar",
                    cmap=self.cmap,
                    clim=self.clim,
                    show_scalar_bar=False,
                    name="particles",
                    smooth_shading=True,
                )
            else:
                plot.remove_actor("particles")
            plot.add_text(text, position="upper_left", font_size=12, color="black", name="time")
            plot.render()
            images.append(np.asarray(plot.screenshot(return_img=True)))
        return images[0], images[1]

    def close(self) -> None:
        self.side.close()
        self.front.close()


def _write_png(path: Path, img: np.ndarray) -> None:
    import imageio.v3 as iio

    tmp = path.with_name(path.name + ".tmp.png")
    iio.imwrite(tmp, img)
    os.replace(tmp, path)


def combine(side: np.ndarray, front: np.ndarray) -> np.ndarray:
    """Side and front view next to each other (front padded to the side's height)."""
    h = max(side.shape[0], front.shape[0])
    pad = lambda a: np.pad(a, ((0, h - a.shape[0]), (0, 0), (0, 0)), constant_values=255)
    return np.concatenate([pad(side[..., :3]), pad(front[..., :3])], axis=1)


def frames_of(vtu_dir: Path) -> list[tuple[float, str]]:
    """(time, particles file) of every frame of a series, in time order."""
    pvd = vtu_dir / PVD_NAME
    if not pvd.is_file():
        raise SettingError(
            "RUN_DIR",
            str(vtu_dir.parent),
            "a run folder with vtu/spray.pvd (run 'shotcrete run ... --vtu' first)",
        )
    return sorted((e["time"], e["file"]) for e in read_pvd(pvd) if e["part"] == 0)


def render_run(
    run_dir: str | os.PathLike,
    movie: bool = False,
    color_by: str = "state",
    fps: int = 10,
    every: int = 1,
    max_frames: int | None = None,
    only: list[int] | None = None,
    log=None,
) -> dict:
    """Render a run's series (module docstring); returns the files written and timings.

    Args:
        every: render every k-th frame; max_frames: at most this many; only: these frame
            numbers of the series (after ``every``).  Output files are numbered 0, 1, ...
    """
    import meshio

    run_dir = Path(run_dir)
    vtu_dir = run_dir / "vtu"
    frames = frames_of(vtu_dir)
    if color_by not in COLOR_BY:
        raise SettingError("--color-by", color_by, " or ".join(COLOR_BY))
    if not (isinstance(fps, int) and 1 <= fps <= 120):
        raise SettingError("--fps", fps, "an integer 1..120")
    if not (isinstance(every, int) and every >= 1):
        raise SettingError("--every", every, "an integer >= 1 (render every k-th frame)")
    frames = frames[::every]
    if only is not None:
        frames = [frames[k] for k in only]
    if max_frames is not None:
        frames = frames[:max_frames]
    info = json.loads((vtu_dir / SCENE_NAME).read_text())
    pv = _pv()
    walls = pv.read(str(vtu_dir / WALLS_NAME))
    out = run_dir / "render"
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    views = _Views(info, walls, color_by)
    t_setup = time.perf_counter() - t0
    writer = None
    mp4 = out / "spray.mp4"
    if movie:
        import imageio.v2 as iio2

        tmp_mp4 = out / "spray.tmp.mp4"
        writer = iio2.get_writer(str(tmp_mp4), fps=fps, codec="libx264", quality=7, macro_block_size=16)
    written = []
    t1 = time.perf_counter()
    try:
        for k, (t, f) in enumerate(frames):
            m = meshio.read(f)
            pd = m.point_data
            side, front = views.draw(m.points, pd["radius"], pd["state"], pd["speed"], t)
            ps, pf = out / f"side_{k:04d}.png", out / f"front_{k:04d}.png"
            _write_png(ps, side)
            _write_png(pf, front)
            written += [str(ps), str(pf)]
            if writer is not None:
                writer.append_data(combine(side, front))
            if log:
                log(f"  frame {k + 1}/{len(frames)}  t = {t * 1e3:.1f} ms")
    finally:
        views.close()
        if writer is not None:
            writer.close()
    if movie:
        os.replace(tmp_mp4, mp4)
    per_frame = (time.perf_counter() - t1) / max(len(frames), 1)
    return {
        "frames": len(frames),
        "pngs": written,
        "movie": str(mp4) if movie else None,
        "setup_s": t_setup,
        "per_frame_s": per_frame,
    }


def render_arrays(
    snap: dict,
    state: np.ndarray,
    sim,
    info: dict,
    path: str,
    time_s: float,
    size: tuple[int, int] = SIDE_SIZE,
) -> str:
    """One side view of a live state (the live view's fallback without GGUI): ``sim``'s walls,
    ``info`` the scene's geometry (``scene.json``)."""
    from .vtk import walls_mesh

    pv = _pv()
    walls = pv.from_meshio(walls_mesh(sim))
    views = _Views(info, walls, "state", side_size=size)
    try:
        act = snap["active"] != 0
        side, _ = views.draw(
            snap["x"][act], snap["r"][act], state[act], np.linalg.norm(snap["v"][act], axis=1), time_s
        )
    finally:
        views.close()
    _write_png(Path(path), side)
    return path
