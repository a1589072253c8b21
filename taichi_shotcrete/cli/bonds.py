"""``shotcrete bonds``: the bonds of a parameter set in closed form, and the capture margins."""

from __future__ import annotations

import json

from .common import base_config


def cmd_bonds(args) -> int:
    from ..shotcrete.bond_report import bond_markdown, bond_report

    rep = bond_report(base_config(args))
    if args.json:
        print(json.dumps(rep, indent=1, default=float), file=args.out_stream)
    else:
        print(bond_markdown(rep), file=args.out_stream, end="")
    return 0
