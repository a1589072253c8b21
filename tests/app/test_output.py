"""Output: VTU/PVD series, off-screen frames and movies, the live view, checkpoints and resume.

One tiny spray (164 particles, 0.03 s simulated) is run in this process with every output on;
the kill-and-resume test runs the same spray through the CLI and must reproduce its figures
bitwise (one thread).
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from taichi_shotcrete.errors import SettingError

TINY = {
    "batch_length_m": "0.01",
    "max_time_s": "0.03",
    "spray_distance_m": "0.3",
    "relax_cycles": "500",
    "bond_strength_scale": "20",
}  # calibrated strength: a deposit forms (uncalibrated, ~99 % rebounds)
VTU_EVERY = 0.004
CKPT_EVERY = 0.01
FIGURES = (
    "rebound_pct",
    "spray_range_mm",
    "rebound_mortar_pct",
    "rebound_aggregate_pct",
    "mass_sprayed_kg",
    "mass_stuck_kg",
)


def _cfg():
    from taichi_shotcrete.shotcrete import preset

    return preset("quick").with_settings(TINY)


@pytest.fixture(scope="module")
def spray(tmp_path_factory):
    """The tiny spray with VTU series, checkpoints and the off-screen live view."""
    from taichi_shotcrete.output.run import RunOutputs, for_seed, options
    from taichi_shotcrete.shotcrete.scene import SprayScene

    out = tmp_path_factory.mktemp("spray")
    opts = for_seed(
        options(
            out, vtu=True, vtu_every_s=VTU_EVERY, checkpoint_every_s=CKPT_EVERY, view=True, view_every_s=0.01
        ),
        1,
    )
    outputs = RunOutputs(opts)
    scene = SprayScene(_cfg(), 1)
    t0 = time.perf_counter()
    result = scene.run(output=outputs)
    return {
        "dir": out,
        "scene": scene,
        "outputs": outputs,
        "result": result,
        "wall_s": time.perf_counter() - t0,
    }


def test_vtu_round_trip(spray, tmp_path):
    import meshio

    from taichi_shotcrete.output.vtk import VtuSeries

    scene = spray["scene"]
    snap = scene.sim.state.snapshot()
    series = VtuSeries(tmp_path)
    path = series.write_frame(scene.sim, scene.particle_states(snap))
    m = meshio.read(path)
    act = np.flatnonzero(snap["active"] != 0)
    assert m.cells[0].type == "vertex" and len(m.cells[0].data) == len(act)
    np.testing.assert_array_equal(m.points, snap["x"][act])
    np.testing.assert_array_equal(m.point_data["radius"], snap["r"][act])
    np.testing.assert_array_equal(m.point_data["velocity"], snap["v"][act])
    np.testing.assert_array_equal(m.point_data["angular_velocity"], snap["w"][act])
    np.testing.assert_array_equal(m.point_data["material"], snap["mat"][act])
    np.testing.assert_array_equal(m.point_data["id"], act)
    assert set(np.unique(m.point_data["state"])) <= {0, 1, 2, 3}
    b = meshio.read(tmp_path / "bonds_0000.vtu")
    bonds = scene.sim.bonds()
    keep = (snap["active"][bonds["owner"]] != 0) & np.where(
        bonds["partner"] >= 0, snap["active"][np.maximum(bonds["partner"], 0)] != 0, True
    )
    assert b.cells[0].type == "line" and len(b.cells[0].data) == keep.sum()
    np.testing.assert_array_equal(b.cell_data["fn"][0], bonds["fn"][keep])
    np.testing.assert_array_equal(b.cell_data["state"][0], bonds["state"][keep])
    np.testing.assert_array_equal(b.points[0::2], snap["x"][bonds["owner"][keep]])
    assert not list(tmp_path.glob("*.tmp"))


def test_pvd_lists_every_frame_and_pyvista_reads_it(spray):
    import pyvista as pv

    from taichi_shotcrete.output.vtk import read_pvd

    vtu = spray["dir"] / "vtu"
    frames = spray["outputs"].series.frames
    # frame 0 at launch, one per VTU_EVERY, one at the end
    assert len(frames) == int(spray["result"]["simulated_s"] / VTU_EVERY) + 2
    times = [t for t, _, _ in frames]
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    assert np.all(np.diff(times)[:-1] >= VTU_EVERY * (1 - 1e-9))
    entries = read_pvd(vtu / "spray.pvd")
    assert sorted({e["time"] for e in entries}) == times
    assert {e["part"] for e in entries} == {0, 1, 2}
    reader = pv.get_reader(str(vtu / "spray.pvd"))
    np.testing.assert_allclose(reader.time_values, times)
    for _, p, b in frames:
        mp = pv.read(str(vtu / p))
        assert {"radius", "velocity", "angular_velocity", "material", "state", "contacts"} <= set(
            mp.point_data
        )
        assert set(np.unique(mp.celltypes)) <= {pv.CellType.VERTEX}
        mb = pv.read(str(vtu / b))
        assert mb.n_cells == 0 or set(np.unique(mb.celltypes)) == {pv.CellType.LINE}
    walls = pv.read(str(vtu / "walls.vtu"))
    assert walls.n_cells > 0 and "wall" in walls.cell_data
    # the last frame holds a deposit: particles stuck on the wall
    last = pv.read(str(vtu / frames[-1][1]))
    assert (last.point_data["state"] == 2).any()


def _colour_pixels(img: np.ndarray, hexcol: str, tol: int = 60) -> np.ndarray:
    rgb = np.array([int(hexcol[i : i + 2], 16) for i in (1, 3, 5)])
    return np.abs(img[..., :3].astype(int) - rgb).sum(-1) < tol


@pytest.fixture(scope="module")
def rendered(spray):
    from taichi_shotcrete.output.render import render_run

    n = len(spray["outputs"].series.frames)
    t0 = time.perf_counter()
    r = render_run(spray["dir"], movie=True, only=[n // 3, n - 1])
    r["wall_s"] = time.perf_counter() - t0
    return r


def test_rendered_frames_show_jet_and_deposit(spray, rendered):
    import imageio.v3 as iio

    from taichi_shotcrete.output.render import STATE_HEX

    out = spray["dir"] / "render"
    side0 = iio.imread(out / "side_0000.png")
    front1 = iio.imread(out / "front_0001.png")
    side1 = iio.imread(out / "side_0001.png")
    # early frame: blue particles in flight between the nozzle (left) and the wall (right)
    w = side0.shape[1]
    blue = _colour_pixels(side0, STATE_HEX[1])
    assert blue[:, w // 4 :].sum() > 200
    # last frame: green (stuck) particles near the wall in the side view, and on the front view
    green_side = _colour_pixels(side1, STATE_HEX[2])
    assert green_side[:, int(0.8 * w) :].sum() > 50
    fh, fw = front1.shape[:2]
    green_front = _colour_pixels(front1, STATE_HEX[2])
    assert green_front[fh // 4 : 3 * fh // 4, fw // 4 : 3 * fw // 4].sum() > 50


def test_movie_has_one_frame_per_rendered_frame(spray, rendered):
    import imageio.v2 as iio2

    assert rendered["frames"] == 2 and Path(rendered["movie"]).name == "spray.mp4"
    rd = iio2.get_reader(rendered["movie"])
    try:
        assert rd.count_frames() == 2
        assert rd.get_data(0).shape[:2] == (480, 1440)
    finally:
        rd.close()


def test_live_view_off_screen_frames(spray):
    import imageio.v3 as iio

    from taichi_shotcrete.output.live import STATE_RGB

    view = spray["outputs"].view
    assert view.backend in ("ggui", "pyvista")
    assert len(view.saved) >= 3
    img = iio.imread(view.saved[len(view.saved) // 2])
    assert img.shape[:2] == (540, 960)
    hexes = ["#" + "".join(f"{round(255 * c):02x}" for c in rgb) for rgb in STATE_RGB[1:]]
    coloured = sum(_colour_pixels(img, h, tol=90).sum() for h in hexes)
    assert coloured > 100, "no particle colours in the live view frame"


def test_checkpoint_restores_every_field(spray, tmp_path):
    from taichi_shotcrete.output import checkpoint

    scene = spray["scene"]
    since = scene._stuck_since.copy()  # the deposit damping's clock: some particles stuck, some not
    assert np.isfinite(since).any() and np.isinf(since).any()
    info = checkpoint.save(
        tmp_path / "c.npz",
        scene.sim,
        {"arrived_at": None, "next_frame": 0.0, "n_frames": 0},
        *scene.checkpoint_state(),
    )
    before = {k: f.to_numpy() for k, f in checkpoint.fields(scene.sim).items()}
    t, steps = scene.sim.time, scene.sim.steps
    scene.sim.state.x.fill(0)
    scene.sim.nbr.hist.fill(1)
    scene.sim.time = 0.0
    scene._stuck_since = None
    got = checkpoint.load(tmp_path / "c.npz", scene.sim, expect={"seed": scene.seed})
    scene.restore_checkpoint_state(got["arrays"], got["values"])
    assert got["loop"]["n_frames"] == 0 and scene.sim.time == t and scene.sim.steps == steps
    np.testing.assert_array_equal(scene._stuck_since, since)
    for k, f in checkpoint.fields(scene.sim).items():
        np.testing.assert_array_equal(f.to_numpy(), before[k], err_msg=k)
    assert {"contacts:hist_w", "nbr:hist", "nbr:x_build", "nbr.fine:count", "state:x", "bonds:fn"} <= set(
        before
    )
    assert info["bytes"] > 0
    other = _cfg().with_settings({"speed_m_s": "25"})
    with pytest.raises(SettingError, match="--resume"):
        checkpoint.load(tmp_path / "c.npz", scene.sim, expect={"cfg": other.as_dict(), "seed": scene.seed})
    with pytest.raises(SettingError, match="--resume"):
        checkpoint.load(
            tmp_path / "c.npz", scene.sim, expect={"cfg": scene.cfg.as_dict(), "seed": scene.seed + 1}
        )


def _cli(*args, **kw):
    return [sys.executable, "-m", "taichi_shotcrete.cli", *args]


def test_bad_output_options_are_refused_before_work(tmp_path, capsys):
    from taichi_shotcrete import cli

    assert cli.main(["run", "--quick", "--out", str(tmp_path / "a"), "--vtu-every", "-1"]) == 2
    assert "--vtu-every" in capsys.readouterr().err
    assert cli.main(["run", "--resume", str(tmp_path / "none")]) == 2
    assert "--resume" in capsys.readouterr().err
    assert cli.main(["render", str(tmp_path)]) == 2
    assert "vtu/spray.pvd" in capsys.readouterr().err
    assert not (tmp_path / "a" / "runs").exists()


def test_killed_run_resumes_to_the_same_figures(spray, tmp_path):
    """SIGKILL after the first checkpoint, ``--resume``: the figures of the uninterrupted
    in-process spray, bitwise; the VTU series stays readable throughout (pyvista: meshio
    5.3 cannot read a VTU with no cells, such as a bonds file before the first bond)."""
    import pyvista as pv

    from taichi_shotcrete.batch.replicates import summarize
    from taichi_shotcrete.output.vtk import read_pvd

    d = tmp_path / "run"
    sets = [a for k, v in TINY.items() for a in ("--set", f"{k}={v}")]
    args = _cli(
        "run",
        "--quick",
        "--seeds",
        "1",
        "--workers",
        "1",
        "--threads",
        "1",
        *sets,
        "--vtu",
        "--vtu-every",
        str(VTU_EVERY),
        "--checkpoint-every",
        str(CKPT_EVERY),
        "--frames",
        "--trace",
        "--out",
        str(d),
    )
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    ck = d / "checkpoints" / "seed_1.npz"
    t0 = time.time()
    while not ck.exists() and p.poll() is None and time.time() - t0 < 300:
        time.sleep(0.1)
    assert ck.exists(), p.communicate()[1][-2000:]
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    assert not (d / "summary.json").exists()
    for e in read_pvd(d / "vtu" / "spray.pvd"):  # the half-written series is readable
        pv.read(e["file"])
    frames_before = sorted(f.name for f in (d / "frames").glob("frame_*.png"))
    trace = d / "trace" / "seed_1.csv"
    rows_before = trace.read_text().splitlines() if trace.exists() else []
    q = subprocess.run(
        _cli("run", "--resume", str(d)), capture_output=True, text=True, timeout=600, check=False
    )
    assert q.returncode == 0, q.stderr[-3000:]
    assert "resumed from" in q.stderr
    got = json.loads((d / "summary.json").read_text())
    want = summarize([spray["result"]], _cfg())
    for k in FIGURES:
        assert got[k] == want[k], k
    for k in ("steps", "simulated_s", "stop_reason"):
        assert got["per_seed"][0][k] == want["per_seed"][0][k], k
    assert not ck.exists()  # removed once the seed's result is stored
    entries = read_pvd(d / "vtu" / "spray.pvd")
    times = sorted({e["time"] for e in entries})
    assert times == [t for t, _, _ in spray["outputs"].series.frames]
    for e in entries:
        pv.read(e["file"])
    # --frames and --trace go on: the frames drawn before the kill are kept and continued, the
    # trace keeps its rows and its one header, its times increasing
    frames_after = sorted(f.name for f in (d / "frames").glob("frame_*.png"))
    assert frames_before and frames_after[: len(frames_before)] == frames_before
    assert (d / "frames" / "final.png").exists() and (d / "trace.png").exists()
    rows = trace.read_text().splitlines()
    assert rows[: len(rows_before)] == rows_before and rows.count(rows[0]) == 1
    t = [float(r.split(",")[0]) for r in rows[1:]]
    assert len(t) > len(rows_before) - 1 and all(b > a for a, b in zip(t, t[1:]))
