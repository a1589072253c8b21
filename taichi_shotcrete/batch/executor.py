"""One executor for every batch of spraying runs (replicates, calibration trials, sweep points).

A batch is a list of :class:`Job` (settings + seed).  Each job has a content key, the hash
of its settings, seed and backend, and its result is stored as ``STORE/<key>.json`` the
moment it comes back (written to a temporary name, then renamed).  A batch started again
with the same store skips every job whose result is there, so killing a sweep or a
calibration loses only the runs in flight, and no run is ever done twice or mixed with runs
of other settings.

Where the runs execute:

* default: a local process pool (``spawn``; one Taichi runtime per worker, one thread each);
* ``dask="tcp://host:8786"`` (or a scheduler file path, or a ``distributed.Client``): an
  existing Dask distributed cluster.  Every worker needs this package installed; workers
  should run one thread each (``--nthreads 1``), since each run is a single-threaded Taichi
  process.  Results come back to the client, which stores them.

Progress (runs done, running, left, elapsed, estimate of the time left) goes to ``log``.
What a whole job of many batches costs (a residual loop) is counted by :func:`record_runs`.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import SettingError
from ..shotcrete import store_keys
from ..shotcrete.job import run_spray


@dataclass(frozen=True)
class Job:
    """One spraying run: the settings (``SprayConfig.as_dict()``), a seed, a backend, and a
    free-form ``tag`` (group, design point, ...) that is stored with the result but is not
    part of the key."""

    cfg: dict
    seed: int
    arch: str = "cpu"
    tag: dict = field(default_factory=dict, compare=False, hash=False)
    #: keyword arguments for the run function beyond (cfg, seed, arch), e.g. where a run writes
    #: its frames; not part of the key (they change what is written, not the result)
    extra: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def key(self) -> str:
        what = {"cfg": store_keys.key_settings(self.cfg), "seed": int(self.seed), "arch": self.arch}
        if store_keys.MODEL_REVISION > 1:
            what["revision"] = store_keys.MODEL_REVISION
        text = json.dumps(what, sort_keys=True, default=float)
        return hashlib.sha1(text.encode()).hexdigest()[:16]


def run_spray_subprocess(cfg: dict, seed: int, arch: str, **extra) -> dict:
    """:func:`run_spray` in a fresh Python process.

    A second simulation built in the same process compiles its kernels again (about 10 s),
    while a fresh process loads them from Taichi's offline cache (about 2 s); and a Dask
    worker is a daemon process, which may not fork a multiprocessing child.  So every
    Dask task runs its simulation in a subprocess.
    """
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory(prefix="shotcrete_job_") as d:
        job, out = Path(d) / "job.json", Path(d) / "result.json"
        job.write_text(
            json.dumps({"cfg": cfg, "seed": int(seed), "arch": arch, "extra": extra}, default=float)
        )
        p = subprocess.run(
            [sys.executable, "-m", "taichi_shotcrete.batch.executor", str(job), str(out)],
            capture_output=True,
            text=True,
        )
        if p.returncode != 0 or not out.exists():
            raise RuntimeError(
                f"spraying run (seed {seed}) failed with exit code {p.returncode}:\n{p.stderr[-4000:]}"
            )
        return json.loads(out.read_text())


def write_json(path: Path, data: dict, indent: int | None = None) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename (never a torn file)."""
    tmp = path.with_suffix(".json.tmp")
    with open(tmp, "w") as f:
        json.dump(data, f, default=float, indent=indent)
    os.replace(tmp, path)


def connect_dask(address):
    """A ``distributed.Client`` for an address (``tcp://...``), a scheduler file, or a client."""
    try:
        from dask.distributed import Client
    except ImportError:  # pragma: no cover - depends on the install
        raise SettingError(
            "--dask", address, "a Dask scheduler; install the extra: pip install -e '.[dask]'"
        ) from None
    if isinstance(address, Client):
        return address
    text = str(address)
    if os.path.exists(text):
        return Client(scheduler_file=text, timeout="20s")
    if "://" not in text and ":" not in text:
        raise SettingError(
            "--dask", text, "a scheduler address such as tcp://10.0.0.5:8786 or a scheduler file"
        )
    try:
        return Client(text, timeout="20s")
    except OSError as e:
        raise SettingError("--dask", text, f"a reachable Dask scheduler ({e})") from None


def stored_result(store: str | Path, job: Job, stem=None) -> dict | None:
    """The result of ``job`` in ``store`` (``STORE/<stem(job)>.json``, by default the content
    key), or None when it has not been run (or its file does not parse)."""
    p = Path(store) / f"{(stem or (lambda j: j.key))(job)}.json"
    if not p.exists():
        return None
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError:
        return None  # a torn file cannot exist (rename), but a hand-edited one can: redo it


#: The open run ledgers of :func:`record_runs`, innermost last.
_LEDGERS: list[dict] = []


@contextmanager
def record_runs():
    """Count every run the batches inside ask for, whether they run it or find it stored:
    yields ``{key: {"wall_time_s": the run's own wall time, "ran": run by a batch inside}}``,
    filled as the batches end (a failed run is left out)."""
    ledger: dict = {}
    _LEDGERS.append(ledger)
    try:
        yield ledger
    finally:
        _LEDGERS.remove(ledger)


def current_ledger() -> dict | None:
    """The innermost open ledger of :func:`record_runs`, or None."""
    return _LEDGERS[-1] if _LEDGERS else None


def ledger_cost(ledger: dict) -> dict:
    """A ledger's totals: ``runs`` and ``core_s`` (every run asked for, its wall time on one
    core), ``runs_now`` and ``core_s_now`` (those run inside, not taken from the store)."""
    w = [v["wall_time_s"] for v in ledger.values()]
    now = [v["wall_time_s"] for v in ledger.values() if v["ran"]]
    return {"runs": len(w), "core_s": float(sum(w)), "runs_now": len(now), "core_s_now": float(sum(now))}


def _enter_in_ledgers(results: dict, ran: set) -> None:
    for ledger in _LEDGERS:
        for k, r in results.items():
            if k not in ledger and "failed" not in r:
                ledger[k] = {"wall_time_s": float(r.get("wall_time_s", float("nan"))), "ran": k in ran}


def run_jobs(
    jobs: list[Job],
    store: str | Path,
    workers: int = 2,
    dask=None,
    log=print,
    fn=run_spray,
    label: str = "runs",
    allow_failures: bool = False,
    name=None,
) -> list[dict]:
    """Run every job not yet in ``store``; return the results in the order of ``jobs``.

    ``name(job)``: the stored file's stem (default the content key, ``STORE/<key>.json``;
    ``shotcrete run`` stores ``seed_<k>.json``).

    ``workers`` local processes (0: in this process, one run after another), or the Dask
    cluster ``dask`` (an address, a scheduler file or a Client).

    ``fn(cfg, seed, arch)`` does one run (a module-level function, so it can be sent to
    worker processes); it gets ``job.extra`` as keyword arguments.  Each result gets ``key``
    and ``tag`` added.

    A run that raises does not stop the batch: its error goes to ``STORE/<key>.failed.txt``
    and the others go on.  At the end, failed runs raise a SimulationError naming them
    (``allow_failures``: they come back as ``{"failed": message}`` with NaN figures instead,
    and are tried again by the next call).
    """
    from ..errors import SimulationError

    failures: dict[str, str] = {}
    store = Path(store)
    store.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}
    todo: list[Job] = []
    seen = set()
    stem = name if name is not None else (lambda job: job.key)
    for j in jobs:
        if j.key in seen:
            continue
        seen.add(j.key)
        r = stored_result(store, j, stem)
        if r is not None:
            results[j.key] = r
            continue
        todo.append(j)
    if todo:
        n_total = len(seen)
        log(
            f"  {label}: {n_total - len(todo)} of {n_total} already stored in {store}, {len(todo)} to run"
            + (
                " on the Dask cluster"
                if dask is not None
                else " in this process"
                if workers == 0
                else f" on {max(1, min(workers, len(todo)))} local worker(s)"
            )
        )
        t0 = time.perf_counter()

        def failed(job: Job, err: BaseException) -> None:
            msg = f"{type(err).__name__}: {err}"
            failures[job.key] = msg
            (store / f"{stem(job)}.failed.txt").write_text(
                json.dumps({"cfg": job.cfg, "seed": job.seed, "tag": job.tag}, default=float)
                + "\n"
                + msg
                + "\n"
            )
            log(
                f"  {label}: run {' '.join(f'{k}={v}' for k, v in job.tag.items())} seed {job.seed} FAILED "
                f"({msg[:300]});"
                f" details in {store / (stem(job) + '.failed.txt')}"
            )

        def finished(job: Job, res: dict, running: int) -> None:
            res = dict(res) | {
                "key": job.key,
                "tag": job.tag,
                "seed": job.seed,
                "model_revision": store_keys.MODEL_REVISION,
            }
            write_json(store / f"{stem(job)}.json", res)
            results[job.key] = res
            done = len(results)
            el = time.perf_counter() - t0
            ran = done - (n_total - len(todo))
            left = n_total - done
            eta = el / ran * left if ran else 0.0  # el / ran: the batch's time per run, workers included
            desc = " ".join(f"{k}={v}" for k, v in job.tag.items())
            log(
                f"  {label} done {done}/{n_total}, running {running}, left {left - running}; {desc} seed "
                f"{job.seed}: "
                f"rebound {res.get('rebound_pct', float('nan')):.2f} %, range "
                f"{res.get('spray_range_mm', float('nan')):.0f} mm;"
                f" {el:.0f} s elapsed, about {eta:.0f} s left"
            )

        if dask is None and workers == 0:  # in this process, one after another (debugging, tests)
            for j in todo:
                try:
                    res = fn(j.cfg, j.seed, j.arch, **j.extra)
                except Exception as e:  # noqa: BLE001 - recorded, reported at the end
                    failed(j, e)
                    continue
                finished(j, res, 0)
        elif dask is not None:
            from dask.distributed import as_completed as das_completed

            client = connect_dask(dask)
            task = run_spray_subprocess if fn is run_spray else fn
            futs = {
                client.submit(task, j.cfg, j.seed, j.arch, pure=False, key=f"spray-{j.key}", **j.extra): j
                for j in todo
            }
            for fut in das_completed(list(futs)):
                try:
                    res = fut.result()
                except Exception as e:  # noqa: BLE001
                    failed(futs[fut], e)
                    continue
                finished(futs[fut], res, sum(1 for f in futs if not f.done()))
        else:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed

            nw = max(1, min(workers, len(todo)))
            # a fresh process per run: kernels come from the offline cache instead of being
            # compiled again for a second simulation in the same process
            with ProcessPoolExecutor(
                max_workers=nw, mp_context=mp.get_context("spawn"), max_tasks_per_child=1
            ) as ex:
                futs = {ex.submit(fn, j.cfg, j.seed, j.arch, **j.extra): j for j in todo}
                for fut in as_completed(futs):
                    running = min(nw, sum(1 for f in futs if not f.done()))
                    try:
                        res = fut.result()
                    except Exception as e:  # noqa: BLE001
                        failed(futs[fut], e)
                        continue
                    finished(futs[fut], res, running)
    if failures:
        if not allow_failures:
            raise SimulationError(
                f"{len(failures)} of {len(seen)} {label} failed (the {len(results)} finished are "
                f"stored in {store}; run again to retry): "
                + "; ".join(f"{k}: {m[:200]}" for k, m in list(failures.items())[:3])
            )
        nan = float("nan")
        for k, m in failures.items():
            results[k] = {
                "failed": m,
                "rebound_pct": nan,
                "spray_range_mm": nan,
                "particles": 0,
                "wall_time_s": nan,
                "key": k,
            }
    _enter_in_ledgers(results, {j.key for j in todo})
    return [results[j.key] for j in jobs]


__all__ = [
    "Job",
    "connect_dask",
    "current_ledger",
    "ledger_cost",
    "record_runs",
    "run_jobs",
    "run_spray_subprocess",
]


if __name__ == "__main__":  # python -m taichi_shotcrete.batch.executor JOB.json RESULT.json
    import sys

    spec = json.loads(Path(sys.argv[1]).read_text())
    write_json(Path(sys.argv[2]), run_spray(spec["cfg"], spec["seed"], spec["arch"], **spec.get("extra", {})))
