"""One spray: a setting of aggregate size, spray distance and contraction angle over a few seeds.

    python scenes/spray.py                       # quick preset, 15 mm, 1.0 m, 6 deg, 2 seeds
    python scenes/spray.py --set aggregate_mm=5-11 --set spray_distance_m=0.9 --seeds 5

Same as ``shotcrete run``; writes outputs/spray/summary.json and frames of seed 1.
"""

import sys

from taichi_shotcrete.cli import scene_script

if __name__ == "__main__":
    sys.exit(scene_script("run", "outputs/spray", sys.argv[1:] + ["--frames"]))
