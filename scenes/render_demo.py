"""A spray rendered: seed 1 writes its VTU series, then off-screen pyvista frames and an MP4.

    python scenes/render_demo.py                 # quick preset, 15 mm, 1.0 m, 6 deg, one seed
    python scenes/render_demo.py --set bond_strength_scale=20 --default

Same as ``shotcrete run --vtu`` followed by ``shotcrete render OUT --movie``; writes
outputs/render_demo/vtu/spray.pvd (open it in ParaView), outputs/render_demo/render/side_*.png,
front_*.png and spray.mp4.
"""

import sys

from taichi_shotcrete.cli import main, scene_script

OUT = "outputs/render_demo"

if __name__ == "__main__":
    args = sys.argv[1:]
    if "--seeds" not in args:
        args += ["--seeds", "1"]
    rc = scene_script("run", OUT, args + ["--vtu", "--vtu-every", "0.01"])
    if rc == 0:
        rc = main(["render", OUT, "--movie"])
    sys.exit(rc)
