"""The paper's 8 field-test groups beside the field's and the paper's values.

    python scenes/field_test.py            # quick preset, 2 seeds (about 4 minutes on 2 cores)
    python scenes/field_test.py --default --seeds 5

Same as ``shotcrete field-test``; writes outputs/field_test/field_test.csv and .png.
"""

import sys

from taichi_shotcrete.cli import scene_script

if __name__ == "__main__":
    sys.exit(scene_script("field-test", "outputs/field_test", sys.argv[1:]))
