"""What the subcommands share: the option table and the helper that adds options from it, the
runtime options, ``--set`` parsing, the base configuration (preset, ``--params``, ``--set``),
the calibration parameters, the Dask client and the log."""

from __future__ import annotations

import argparse
import sys

#: Every option more than one subcommand has: flags and add_argument keywords (the help a
#: subcommand words differently is given where it adds the option, ``add_options``).
OPTIONS: dict[str, tuple[tuple[str, ...], dict]] = {
    "set": (
        ("--set",),
        {"action": "append", "metavar": "KEY=VALUE", "help": "change a scene setting for all runs"},
    ),
    "params": (
        ("--params",),
        {
            "default": None,
            "help": "parameter set: a TOML [settings] file (e.g. outputs/calibrate/fitted.toml) or a "
            "packaged name: paper (Table 6 as published, the default), calibrated-quick, pfc-faithful, "
            "impact-bonds",
        },
    ),
    "quick": (("--quick",), {"action": "store_true", "help": "small batch preset"}),
    "emulator": (
        ("--emulator",),
        {
            "default": "rbf",
            "metavar": "rbf|gp",
            "help": "surrogate per group and output: rbf (thin-plate spline, default) or gp (a Gaussian "
            "process that carries the seed noise: measured with --seeds 2 or more, fitted with one)",
        },
    ),
    "out": (("--out",), {"default": None, "help": "output folder"}),
    "seeds": (("--seeds",), {"type": int, "default": 3, "help": "replicates per point (default 3)"}),
    "check_seeds": (
        ("--check-seeds",),
        {"type": int, "default": None, "help": "seeds of the check runs (3; quick 2)"},
    ),
    "data": (
        ("--data",),
        {"default": None, "help": "CSV in the field-test schema (default: the paper's Table 3)"},
    ),
    "param": (
        ("--param",),
        {"action": "append", "metavar": "NAME=LO:HI[:log|lin]", "help": "base parameters to fit"},
    ),
    "space": (
        ("--space",),
        {
            "choices": ("scales", "physical"),
            "default": None,
            "help": "the parameters to fit: scales (bond strength and friction factors, the default) or "
            "physical (the paste's and the stones' own properties with prior ranges, docs/calibration.md); "
            "--param then replaces or adds a parameter by name",
        },
    ),
    "points": (
        ("--points",),
        {"type": int, "default": None, "help": "design points of the base calibration"},
    ),
    "store": (
        ("--store",),
        {"default": None, "help": "folder of stored runs (default OUT/runs; share it with calibrate)"},
    ),
    "workers": (
        ("--workers",),
        {"type": int, "default": 2, "help": "parallel runs in the local pool (default 2)"},
    ),
    "dask": (
        ("--dask",),
        {
            "default": None,
            "metavar": "ADDRESS",
            "help": "run on an existing Dask cluster: scheduler address (tcp://host:8786) or scheduler file",
        },
    ),
    "arch": (
        ("--arch",),
        {
            "default": "cpu",
            "choices": ["cpu", "cuda", "gpu", "vulkan"],
            "help": "Taichi backend (default cpu)",
        },
    ),
    "threads": (("--threads",), {"type": int, "default": None, "help": "CPU threads (default: all cores)"}),
    "precision": (
        ("--precision",),
        {"default": "f64", "choices": ["f32", "f64"], "help": "real type (default f64)"},
    ),
    "publish": (
        ("--publish",),
        {
            "default": None,
            "metavar": "DIR",
            "help": "also write the results as a dated report "
            "DIR/YYYY-MM-DD-<topic>.md with its pictures (the project keeps its own in docs/results)",
        },
    ),
}

#: the option groups: a batch of runs, the Taichi runtime, a base calibration (loop, proof)
BATCH = ("workers", "dask")
RUNTIME = ("arch", "threads", "precision")
BASE_FIT = ("data", "param", "space", "points", "store", "params", "set")


def add_options(p: argparse.ArgumentParser, *names: str, **help_or_kw) -> None:
    """Add the options ``names`` of :data:`OPTIONS` to ``p``.  A keyword named like an option
    gives its help (a string) or keywords that replace the table's (a dict)."""
    for name in names:
        flags, kw = OPTIONS[name]
        over = help_or_kw.get(name)
        kw = kw | ({"help": over} if isinstance(over, str) else (over or {}))
        p.add_argument(*flags, **kw)
    unknown = set(help_or_kw) - set(names)
    if unknown:
        raise TypeError(f"add_options: help for options not added: {sorted(unknown)}")


def init_runtime(args) -> None:
    from .. import runtime

    runtime.init(arch=args.arch, precision=args.precision, threads=args.threads)


def parse_sets(items: list[str]) -> dict:
    from ..errors import SettingError

    out = {}
    for it in items or []:
        if "=" not in it:
            raise SettingError("--set", it, "key=value, e.g. spray_distance_m=0.8")
        k, v = it.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def base_config(args):
    """The preset, then ``--params FILE`` (a calibration's fitted.toml), then ``--set``."""
    return preset_with_params(args).with_settings(parse_sets(args.set))


def fit_params(args) -> list:
    """``--param`` specs (each setting once), or the parameters of ``--space`` (scales by
    default) with ``--param`` replacing or adding a parameter by name."""
    from ..calibration.space import space_params
    from ..calibration.surrogate import parse_param
    from ..errors import SettingError

    given = [parse_param(t) for t in (args.param or [])]
    names = [p.name for p in given]
    if len(set(names)) != len(names):
        raise SettingError("--param", ", ".join(names), "each setting once")
    space = getattr(args, "space", None)
    if given and space is None:
        return given
    params = space_params(space or "scales")
    by_name = {p.name: p for p in given}
    return [by_name.pop(p.name, p) for p in params] + list(by_name.values())


def base_points(args, params) -> int:
    """Design points of a base calibration run by ``loop`` and ``proof`` (the same design, so
    a proof tests the loop's own procedure and shares its stored runs)."""
    return args.points or (len(params) + 6 if args.quick else 4 * len(params) + 4)


#: ``--params NAME``: parameter sets shipped in taichi_shotcrete/data
PACKAGED_PARAMS = {
    "paper": None,  # Table 6 as published: the code's own defaults, no file
    "calibrated-quick": "calibrated_quick.toml",
    "pfc-faithful": "pfc_faithful.toml",
    "impact-bonds": "impact_bonds.toml",
}


def preset_with_params(args):
    """The preset, then ``--params FILE``; a name of the package's own (:data:`PACKAGED_PARAMS`:
    ``calibrated-quick``, the first fit; ``pfc-faithful``, the paper's PFC protocol;
    ``impact-bonds``, the rebuilt adhesion, a candidate default) reads
    its file in ``taichi_shotcrete/data``."""
    from ..shotcrete.settings import preset

    cfg = preset("quick" if args.quick else "default")
    if getattr(args, "params", None):
        from ..calibration.fit_report import read_params_file

        path = args.params
        if path in PACKAGED_PARAMS:
            if PACKAGED_PARAMS[path] is None:
                return cfg
            from ..config import package_data

            path = package_data(PACKAGED_PARAMS[path])
        cfg = cfg.with_settings(read_params_file(path))
    return cfg


def params_label(args) -> str:
    """Which parameters a command runs with, in words (its first line and its summary say it)."""
    name = getattr(args, "params", None)
    if not name or PACKAGED_PARAMS.get(name, "") is None:
        return "Table 6 as published (--params paper: the code's defaults)"
    if name in PACKAGED_PARAMS:
        return f"{name} (taichi_shotcrete/data/{PACKAGED_PARAMS[name]})"
    return f"{name} (a parameter file)"


def say_params(args) -> None:
    """Print :func:`params_label` to stderr, with the ``--set`` changes on top of it."""
    sets = parse_sets(getattr(args, "set", None))
    extra = f"; --set {', '.join(f'{k}={v}' for k, v in sets.items())}" if sets else ""
    print(f"  parameters: {params_label(args)}{extra}", file=sys.stderr, flush=True)


def dask_client(args):
    addr = getattr(args, "dask", None)
    if not addr:
        return None
    from ..batch.executor import connect_dask

    client = connect_dask(addr)
    print(
        f"shotcrete: runs go to the Dask cluster at {client.scheduler.address} "
        f"({len(client.scheduler_info().get('workers', {}))} worker(s))",
        file=sys.stderr,
        flush=True,
    )
    return client


def log(m: str) -> None:
    print(m, file=sys.stderr, flush=True)


def preset_name(args) -> str:
    return "quick" if getattr(args, "quick", False) else "default"


def plus_minus(value: float, half: float, fmt: str = ".2f") -> str:
    """``value +- half``, or ``value +- n/a`` when the interval is not known (one seed)."""
    import math

    return f"{value:{fmt}} +- " + (f"{half:{fmt}}" if math.isfinite(half) else "n/a")


def publish(args, topic: str, body: str, images=()) -> str | None:
    """``--publish DIR``: the command's results as a dated report ``DIR/YYYY-MM-DD-<topic>.md``
    (with the command line, the preset, the model revision and the commit it ran on, then
    ``body``), its pictures copied beside it; an existing report of the same day and topic is
    kept and the new one numbered.  Returns the report's path (None without ``--publish``)."""
    import datetime
    import shutil
    import subprocess
    from pathlib import Path

    from ..shotcrete.store_keys import MODEL_REVISION

    folder = getattr(args, "publish", None)
    if not folder:
        return None
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    day = datetime.date.today().isoformat()
    stem, k = f"{day}-{topic}", 1
    while (d / f"{stem}.md").exists():
        k += 1
        stem = f"{day}-{topic}-{k}"
    try:
        commit = (
            subprocess.run(
                ["git", "-C", str(Path(__file__).resolve().parent), "rev-parse", "--short", "HEAD"],
                capture_output=True,
                text=True,
                timeout=10,
            ).stdout.strip()
            or "unknown"
        )
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"
    lines = [
        f"# {topic} ({day})",
        "",
        f"Command: `shotcrete {' '.join(getattr(args, 'argv', None) or sys.argv[1:])}`; preset "
        f"{'quick' if getattr(args, 'quick', False) else 'default'}; model revision {MODEL_REVISION}; "
        f"commit {commit}. Written by the command (`--publish`).",
        "",
        body.strip(),
        "",
    ]
    for i, img in enumerate(p for p in map(Path, images) if p.exists()):
        name = f"{stem}-{img.stem}{img.suffix}" if len(images) > 1 or i else f"{stem}{img.suffix}"
        shutil.copyfile(img, d / name)
        lines += [f"![{img.stem}]({name})", ""]
    path = d / f"{stem}.md"
    path.write_text("\n".join(lines))
    print(f"report: {path}", file=sys.stderr, flush=True)
    return str(path)
