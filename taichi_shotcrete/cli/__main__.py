"""``python -m taichi_shotcrete.cli``: the ``shotcrete`` command."""

import sys

from . import main

sys.exit(main())
