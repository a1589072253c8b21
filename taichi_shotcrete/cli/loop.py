"""``shotcrete loop`` (residual analysis), ``shotcrete synth`` (synthetic data) and
``shotcrete proof`` (the synthetic proof of the residual analysis)."""

from __future__ import annotations

from pathlib import Path

from .common import (
    base_config,
    base_points,
    dask_client,
    fit_params,
    log,
    parse_sets,
    preset_name,
    preset_with_params,
    publish,
    say_params,
)


def _candidates(text: str | None) -> dict | None:
    """--candidates NAME[,NAME...]: the candidate effects a loop tries (None: all of them)."""
    from ..calibration.candidates import CANDIDATES
    from ..errors import SettingError
    from ..materials import did_you_mean

    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise SettingError("--candidates", text, "one or more of " + ", ".join(CANDIDATES))
    for n in names:
        if n not in CANDIDATES:
            raise SettingError(
                "--candidates", n, "one of " + ", ".join(CANDIDATES), did_you_mean(n, CANDIDATES)
            )
    return {n: CANDIDATES[n] for n in names}


def _pp_mm(text: str, option: str, allowed: str, least: float | None = None) -> tuple[float, float]:
    """``PP,MM``: two numbers (each at least ``least`` where given), else refused naming ``option``."""
    from ..errors import SettingError

    try:
        v = tuple(float(x) for x in text.split(","))
        assert len(v) == 2 and (least is None or min(v) >= least)
    except (ValueError, AssertionError):
        raise SettingError(option, text, allowed) from None
    return v


def _added(args, candidates: dict | None) -> list[str]:
    """--add NAME[,NAME...]: effects the loop adds whatever the ranking says (checked before any run)."""
    from ..calibration.candidates import CANDIDATES
    from ..calibration.loop import check_added
    from ..errors import SettingError

    if args.add is None:
        return []
    names = [n.strip() for n in args.add.split(",") if n.strip()]
    if not names:
        raise SettingError("--add", args.add, "one or more candidate names, each once")
    return check_added(names, candidates if candidates is not None else CANDIDATES, not args.rank_only)


def cmd_loop(args) -> int:
    """Residual analysis: DIR/report.json, report.md, residuals.png, before_after.png."""
    import os

    from ..batch.field import read_groups
    from ..calibration.loop import REFERENCE_SEEDS_MIN, VERDICT_METHODS, run_loop
    from ..errors import SettingError

    if args.verdict not in VERDICT_METHODS:
        raise SettingError(
            "--verdict",
            args.verdict,
            "nested (the nested out-of-sample comparison, default) or ranking (the old rule)",
        )
    groups = read_groups(args.data)
    params = fit_params(args)
    msd_estimate = None
    if args.measurement_sd == "interactions":  # from the data's own interaction contrasts
        from ..calibration.noise import interaction_sd

        msd_estimate = interaction_sd(groups)
        msd = (msd_estimate["rebound_pp"]["sd"], msd_estimate["range_mm"]["sd"])
        log(
            f"loop: measurement sd from the data's {msd_estimate['dof']} interaction contrasts: "
            + "; ".join(
                f"{msd_estimate[k]['sd']:.2f} {u} (95 % {msd_estimate[k]['ci95'][0]:.2f}-"
                f"{msd_estimate[k]['ci95'][1]:.2f})"
                for k, u in (("rebound_pp", "pp"), ("range_mm", "mm"))
            )
        )
    else:
        allowed = "PP,MM: two values >= 0, e.g. 0.3,3, or interactions (estimated from the data)"
        msd = _pp_mm(args.measurement_sd, "--measurement-sd", allowed, least=0.0)
    if args.max_effects is not None and args.max_effects < 0:
        raise SettingError("--max-effects", args.max_effects, "an integer >= 0")
    candidates = _candidates(args.candidates)
    forced = _added(args, candidates)
    base = base_config(args)
    say_params(args)
    out = args.out or os.path.join("outputs", "loop")
    points = base_points(args, params)
    rep = run_loop(
        groups,
        base,
        out,
        params=params,
        points=points,
        seeds=args.seeds,
        candidates=candidates,
        check_seeds=args.check_seeds or (2 if args.quick else 3),
        max_effects=args.max_effects if args.max_effects is not None else (1 if args.quick else 2),
        workers=args.workers,
        dask=dask_client(args),
        arch=args.arch,
        log=log,
        store=args.store,
        measurement_sd=msd,
        # quick: 2 (was 1: one reference run per group, shared by every signature)
        signature_seeds=args.signature_seeds
        if args.signature_seeds is not None
        else (REFERENCE_SEEDS_MIN if args.quick else None),
        verdict_method=args.verdict,
        recalibrate=not args.rank_only,
        prefetch=not args.no_prefetch,
        add=forced,
        power_trials=args.power_trials,
        discriminating_runs=args.discriminate,
        measurement_sd_estimate=msd_estimate,
        emulator=args.emulator,
    )
    o = args.out_stream
    b, f = rep["base_error"], rep["final_error"]
    print(
        f"verdict: {rep['verdict']}; effects added: {', '.join(rep['selected_effects']) or 'none'}"
        + (f" (as asked: {', '.join(rep['forced'])})" if rep["forced"] else "")
        + (f"; traced to (not added): {', '.join(rep['traced_to'])}" if rep["traced_to"] else ""),
        file=o,
    )
    for lab, e in (("base ", b), ("final", f)):
        print(
            f"{lab}: in sample {e['in_sample']['rebound_pp']:.2f} pp / {e['in_sample']['range_mm']:.1f} mm; "
            f"leave one group out {e['loo']['rebound_pp']:.2f} pp / {e['loo']['range_mm']:.1f} mm",
            file=o,
        )
    print(f"written: {os.path.join(out, 'report.json')}, report.md, residuals.png, before_after.png", file=o)
    publish(
        args,
        f"loop-{preset_name(args)}",
        Path(out, "report.md").read_text(),
        [Path(out, "residuals.png"), Path(out, "before_after.png")],
    )
    return 0


def cmd_synth(args) -> int:
    """Synthetic measured data from the simulator with an effect on (field-data schema)."""
    from ..batch.field import read_groups
    from ..calibration.synthetic import synthesize
    from ..errors import SettingError

    if args.seeds < 1:
        raise SettingError("--seeds", args.seeds, "an integer >= 1")
    design = read_groups(args.design, measured=False)
    base = preset_with_params(args)
    say_params(args)
    sets = parse_sets(args.set)
    base.with_settings(sets)  # every --set is a valid scene setting, before any run
    rows = synthesize(
        design,
        base,
        args.out,
        effect=args.effect,
        settings=sets,
        noise_pp=args.noise,
        noise_range_mm=args.range_noise,
        seeds=args.seeds,
        workers=args.workers,
        dask=dask_client(args),
        arch=args.arch,
        log=log,
    )
    print(f"{len(rows)} design points written to {args.out}", file=args.out_stream)
    return 0


def cmd_proof(args) -> int:
    """Synthetic proof of the residual analysis: the confusion table (true effect vs traced)."""
    import os
    from pathlib import Path

    from ..batch.field import read_groups
    from ..calibration.synthetic import synthetic_proof
    from ..errors import SettingError

    groups = read_groups(args.data)
    params = fit_params(args)
    try:
        seeds = tuple(int(v) for v in args.synth_seeds.split(","))
        assert seeds and min(seeds) >= 1
    except (ValueError, AssertionError):
        raise SettingError(
            "--synth-seeds", args.synth_seeds, "seeds >= 1, comma separated, e.g. 1001,1002"
        ) from None
    if args.noise < 0:
        raise SettingError("--noise", args.noise, "a value >= 0 [pp]")
    if args.noise_draws < 1:
        raise SettingError("--noise-draws", args.noise_draws, "an integer >= 1")
    if args.signature_seeds < 1:
        raise SettingError("--signature-seeds", args.signature_seeds, "an integer >= 1")
    if args.stand_in_datasets < 10:
        raise SettingError("--stand-in-datasets", args.stand_in_datasets, "an integer >= 10")
    offset = None
    if args.offset is not None:
        offset = _pp_mm(args.offset, "--offset", "PP,MM: two numbers, e.g. 12,120")
    base = base_config(args)
    say_params(args)
    out = args.out or os.path.join("outputs", "proof")
    points = base_points(args, params)
    rep = synthetic_proof(
        groups,
        base,
        out,
        params=params,
        points=points,
        check_seeds=args.check_seeds or (2 if args.quick else 3),
        signature_seeds=args.signature_seeds,
        offset=offset,
        stand_in_datasets=args.stand_in_datasets,
        synth_seeds=seeds,
        noise_pp=args.noise,
        noise_draws=args.noise_draws,
        workers=args.workers,
        dask=dask_client(args),
        arch=args.arch,
        log=log,
        store=args.store,
    )
    print(Path(out, "confusion.md").read_text(), file=args.out_stream)
    print("the closed-form stand-in on the measured signatures and sd:", file=args.out_stream)
    print(Path(out, "stand_in.md").read_text(), file=args.out_stream)
    print("the field data at this fit:", file=args.out_stream)
    print(Path(out, "field.md").read_text(), file=args.out_stream)
    det = rep["detected_in_half_or_more"]
    print(
        "detected in half the trials or more: "
        + ("; ".join(f"{k} at {', '.join(v)}" for k, v in det.items()) or "none"),
        file=args.out_stream,
    )
    print(
        f"written: {os.path.join(out, 'confusion.csv')}, confusion.md, confusion.png, stand_in.md, field.md, "
        "proof.json",
        file=args.out_stream,
    )
    publish(
        args,
        f"proof-{preset_name(args)}",
        "## Synthetic data made by the simulator\n\n"
        + Path(out, "confusion.md").read_text()
        + "\n## The closed-form stand-in on the measured signatures and sd\n\n"
        + Path(out, "stand_in.md").read_text()
        + "\n## The field data at this fit\n\n"
        + Path(out, "field.md").read_text(),
        [Path(out, "confusion.png")],
    )
    return 0
