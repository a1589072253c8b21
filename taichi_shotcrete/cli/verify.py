"""``shotcrete verify``: the physics verification cases, as a table or JSON."""

from __future__ import annotations

import json
import time

from .common import init_runtime


def cmd_verify(args) -> int:
    from ..verification import check_names, run_cases

    names = check_names(args.names)
    init_runtime(args)
    results = []
    if not args.json:
        print(
            f"{'case':18s} {'measured':>14s} {'expected':>14s} {'rel_error':>10s} {'tolerance':>10s}  result"
        )
    for n in names:
        t0 = time.perf_counter()
        r = run_cases([n])[0]
        results.append(r)
        if not args.json:
            print(
                f"{r.name:18s} {r.measured:14.7g} {r.expected:14.7g} {r.rel_error:10.3g} "
                f"{r.tolerance:10.3g}  {'pass' if r.passed else 'FAIL'}   ({time.perf_counter() - t0:.1f} s)",
                flush=True,
            )
    if args.json:
        keys = ("name", "measured", "expected", "rel_error", "tolerance", "passed")
        print(
            json.dumps(
                [{k: r.as_dict()[k] for k in keys} | {"description": r.description} for r in results],
                indent=1,
            ),
            file=args.out,
        )
    else:
        failed = [r.name for r in results if not r.passed]
        print(f"{len(results) - len(failed)} passed, {len(failed)} failed")
    return 0 if all(r.passed for r in results) else 1
