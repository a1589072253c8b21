"""The paper's 8 field-test groups beside the field's and the paper's values.

    python scenes/field_test.py            # quick preset, 2 seeds (about 4 minutes on 2 cores)
    python scenes/field_test.py --default --seeds 5

Same as ``shotcrete field-test``; writes outputs/field_test/field_test.csv and .png.
"""

import sys

from taichi_shotcrete.cli import main

if __name__ == "__main__":
    args = sys.argv[1:]
    defaults = ["field-test", "--out", "outputs/field_test"]
    if "--seeds" not in args:
        defaults += ["--seeds", "2"]
    if "--default" in args:
        args.remove("--default")
    else:
        defaults.append("--quick")
    sys.exit(main(defaults + args))
