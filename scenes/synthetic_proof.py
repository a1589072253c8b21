"""Synthetic proof of the residual analysis with the real simulator (issue 7): data made with
a known candidate effect (or none) at several strengths and simulator seeds, traced by the
loop's structure test and ranking; writes the confusion table.

    python scenes/synthetic_proof.py          # quick preset (about 2 h on 2 cores from an empty store)
    python scenes/synthetic_proof.py --store outputs/calibrate/runs   # reuse a calibration's runs

Same as ``shotcrete proof``; writes outputs/proof/confusion.csv, .md, .png and proof.json.
"""

import sys

from taichi_shotcrete.cli import main

if __name__ == "__main__":
    args = sys.argv[1:]
    defaults = ["proof", "--out", "outputs/proof"]
    if "--default" in args:
        args.remove("--default")
    else:
        defaults += [
            "--quick",
            "--param",
            "bond_strength_scale=5:60",
            "--param",
            "friction_scale=0.3:3",
            "--points",
            "6",
        ]
    sys.exit(main(defaults + args))
