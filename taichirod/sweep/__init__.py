"""Parameter sweeps on Dask: `taichirod sweep SCENE --vary KEY=VALUES ...` and `taichirod.sweep(...)`.

A sweep is a list of *cases*: the scene with some keys set to one combination
of the varied values (the Cartesian product of the `--vary` lists, or with
`zip` the lists paired element by element). Every case is an ordinary run:
`DIR/<case>/` is exactly what `taichirod run SCENE --set k=v ... --out
DIR/<case>` writes (the same `runner.run_scene`), so `plot`, `render`,
`--resume` and ParaView work on any case. Next to the cases:

  DIR/sweep.toml   the sweep definition (scene, varied keys and values, one [[case]] per case)
  DIR/sweep.csv    one row per case: the varied values, status, wall time, the final value
                   and the minimum and maximum over the run of every diagnostics column
  DIR/.sweep/      one record per finished case (<case>.json) and the per-case locks

Engine: Dask distributed. By default an embedded `LocalCluster` (one process
per worker, one thread each); with `scheduler="tcp://HOST:PORT"` the same
tasks go to a running cluster (its workers must see DIR at the same path: a
shared filesystem). A task runs one case, or with `batch=K` up to K cases
that share array shapes in one `Ensemble` (one kernel launch advances all of
them; each rod's trajectory is bit-identical to its own run, and each case
folder is written exactly as its own run would write it).

Reliability:

* Every case's scene is validated (`load_scene` with the overrides,
  `runner.preflight`) on the driver before anything is submitted or compiled.
* A case that blows up or fails is recorded (status, exit code, reason) and
  the others go on.
* A case's state lives in its folder: a finished case (record + complete
  checkpoint) is skipped when the sweep is run again; an interrupted one
  (a checkpoint that is not complete) continues from it (`run_scene(...,
  resume=True)`, bit-identical to an uninterrupted run); one without a
  checkpoint starts afresh. A worker killed mid-case loses only that case's
  progress since its last checkpoint: Dask gives the task to another worker,
  which resumes it.
* A per-case lock (`DIR/.sweep/<case>.lock`, flock) keeps two tasks (say, an
  orphan of a killed driver still running on a remote worker, and its
  successor) from writing one case at once: the second waits, then finds the
  case finished or resumes it.
* sweep.toml, sweep.csv and the records are written to a temporary name and
  renamed.

The rooms: `plan` (the values, the cases, their scenes), `folder` (DIR/sweep.toml), `records`
(DIR/.sweep/<case>.json and a case folder's state), `worker` (the Dask task: one case or one
Ensemble batch through the runner's loop), `table` (DIR/sweep.csv) and `dask_api` (the one import
of Dask). This module is the driver: the cluster, the submission, the table while cases finish.
(`available_cpus`, `default_workers` and `_connect` live here, not in a submodule, so that
`taichirod.sweep.available_cpus` is the function `_connect` calls.) The command is
`taichirod.cli.sweep`.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import re
import signal
import socket
import sys
import threading
import time

from tqdm import tqdm

from ..errors import UserError
from ..messages import one_line
from .dask_api import distributed
from .folder import STATE_DIR, SWEEP_CSV, SWEEP_TOML, _prepare_folder, check_folder, read_sweep_toml, sweep_toml_text
from .plan import (MAX_CASES, MAX_NAME, Case, Plan, _set_arg, case_name, check_key, combinations, parse_values,
                   parse_vary, plan_sweep, vary_map)
from .records import (BLOWUP, DONE, ERROR, FINISHED, PENDING, _make_record, _write_record, case_state,
                      read_record)
from .table import META_COLUMNS, RUN_COLUMNS, _as_table, _diag_summary, case_row, read_table, write_table
from .worker import run_task

TABLE_EVERY_S = 1.0             # sweep.csv is rewritten at most this often while cases finish (and at the end)

__all__ = ["BLOWUP", "DONE", "ERROR", "FINISHED", "MAX_CASES", "MAX_NAME", "META_COLUMNS", "PENDING", "RUN_COLUMNS",
           "STATE_DIR", "SWEEP_CSV", "SWEEP_TOML", "Case", "Plan", "available_cpus", "case_name", "case_row",
           "case_state", "check_folder", "check_key", "combinations", "default_workers", "parse_values",
           "parse_vary", "plan_sweep", "read_record", "read_sweep_toml", "read_table", "run_plan", "run_task",
           "sweep", "sweep_toml_text", "vary_map", "write_table", "_diag_summary", "_prepare_folder", "_set_arg"]


def _tasks(plan: Plan, todo: list, batch: int) -> list[list]:
    """Cases to run, packed: fresh cases with one batch key in groups of up to
    `batch` (in index order), everything else alone."""
    if batch <= 1:
        return [[c] for c in todo]
    groups: dict = {}
    singles = []
    for c in todo:
        state, _ = case_state(plan.out, c.task())
        if c.batch_key is None or state != "fresh":
            singles.append([c])
        else:
            groups.setdefault(c.batch_key, []).append(c)
    packed = []
    for cs in groups.values():
        packed += [cs[i:i + batch] for i in range(0, len(cs), batch)]
    return sorted(packed + singles, key=lambda cs: cs[0].index)


def available_cpus() -> int:
    """The CPU cores this process may run on (its affinity mask where the OS has one, e.g. a container's
    share), else os.cpu_count()."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def default_workers(n_tasks: int, cpus: int | None = None) -> int:
    """Worker processes of the embedded LocalCluster when --workers is not given: one core left to the
    driver (the scheduler, the client, the table), at least 1, at most one per task. Each worker
    process loads the kernels (~17 s of LLVM on one core) and the driver is busy while cases finish:
    on 2 cores, 5 zajac_unstable cases (32 nodes, t_end 30) took 32 and 38 s with 1 worker and 50 and
    89 s with 2 (the README's table: 25.4 s vs 40.9 s)."""
    cpus = available_cpus() if cpus is None else int(cpus)
    return max(1, min(int(n_tasks), cpus - 1))


def _connect(workers: int | None, scheduler: str | None, n_tasks: int, client=None):
    """(client, cluster, owned): a Dask client to the running cluster at
    `scheduler`, or to a new embedded LocalCluster of `workers` processes."""
    dask_distributed = distributed()
    if client is not None:
        return client, None, False
    if scheduler is not None:
        m = re.fullmatch(r"tcp://\[?([^\]/]+?)\]?:(\d+)/?", scheduler)
        if m:                           # fail fast when nothing listens there (Dask would retry for 20 s)
            try:
                socket.create_connection((m.group(1), int(m.group(2))), timeout=10).close()
            except OSError as exc:
                raise UserError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler "
                                f"({type(exc).__name__}: {one_line(exc)})") from None
        try:
            c = dask_distributed.Client(scheduler, timeout="20s")
        except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, ValueError...
            raise UserError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler "
                            f"({type(exc).__name__}: {one_line(exc)})") from None
        return c, None, True
    n = workers if workers is not None else default_workers(n_tasks)
    # The worker processes start with SIGINT ignored (inherited): Ctrl-C in a terminal reaches the
    # whole process group, and only the driver should act on it (cancel, write sweep.csv, close the
    # cluster); the workers then stop with the cluster, their cases resumable from their checkpoints.
    old = None
    if threading.current_thread() is threading.main_thread():
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        cluster = dask_distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
    except RuntimeError as exc:
        main = sys.modules.get("__main__")
        if getattr(main, "__file__", None) and "failed to start" in str(exc):
            # the workers re-import the main module (multiprocessing spawn): a script calling
            # taichirod.sweep at its top level starts the sweep again in every worker, which fails
            raise UserError(f"sweep: the local Dask workers failed to start ({one_line(exc)}); a script "
                            f"that calls taichirod.sweep must call it under "
                            f"if __name__ == \"__main__\": (Dask's worker processes import the script)") from None
        raise
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)
    return dask_distributed.Client(cluster), cluster, True


def _check_run_args(workers, scheduler, batch, arch) -> None:
    if workers is not None and (int(workers) < 1):
        raise UserError(f"--workers: expected an integer >= 1, got {workers}")
    if workers is not None and scheduler is not None:
        raise UserError("--workers and --scheduler exclude each other (the running cluster has its own workers)")
    if int(batch) < 1:
        raise UserError(f"--batch: expected an integer >= 1, got {batch}")
    if arch not in ("cpu", "gpu", "auto"):
        raise UserError(f"--arch: expected one of cpu, gpu, auto, got {arch!r}")
    if scheduler is not None and not re.fullmatch(r"(tcp|tls|ws|wss|inproc|ucx)://\S+", scheduler):
        raise UserError(f"--scheduler {scheduler!r}: expected an address like tcp://HOST:PORT")


def _close(cl, cluster, owned: bool) -> None:
    if owned:
        cl.close()
        if cluster is not None:
            cluster.close()


def _open(plan: Plan, todo: list, workers, scheduler, batch: int, force: bool, client, wait_for_workers_s: float):
    """(client, cluster, owned) with a worker to run on when there is something to run (else None,
    None, False), and DIR prepared; connects first: an unreachable scheduler changes nothing on disk."""
    cl = cluster = None
    owned = False
    if todo:
        cl, cluster, owned = _connect(workers, scheduler, math.ceil(len(todo) / int(batch)), client)
    try:
        # wait for a worker only when there is something to run: with every case finished no client
        # was made (a rerun of a finished sweep must not fail, or wait, for want of workers)
        if cl is not None and scheduler is not None and client is None:
            try:
                cl.wait_for_workers(1, timeout=wait_for_workers_s)
            except TimeoutError:
                raise UserError(f"--scheduler {scheduler}: no Dask worker joined within "
                                f"{wait_for_workers_s:.0f} s") from None
            except Exception as exc:  # noqa: BLE001 - the scheduler went away (CommClosedError, ...)
                raise UserError(f"--scheduler {scheduler}: lost the connection to the Dask scheduler "
                                f"while waiting for a worker ({type(exc).__name__}: {one_line(exc)})") from None
        _prepare_folder(plan, force)
    except BaseException:
        _close(cl, cluster, owned)
        raise
    return cl, cluster, owned


class _Progress:
    """The driver's view while cases finish: records, table rows, sweep.csv (rewritten at most every
    TABLE_EVERY_S, and at the end) and the progress bar."""

    def __init__(self, plan: Plan, recs: dict):
        self.plan, self.recs = plan, recs
        self.rows = {c.name: case_row(plan, c, recs[c.name]) for c in plan.cases}
        self.bar = None
        self.last_write = -math.inf

    def table(self) -> list:
        return [self.rows[c.name] for c in self.plan.cases]

    def write(self, force: bool = True) -> None:
        if force or time.perf_counter() - self.last_write > TABLE_EVERY_S:     # a large sweep: not on every case
            write_table(self.plan, self.table())
            self.last_write = time.perf_counter()

    def start_bar(self, skipped: int) -> None:
        self.bar = tqdm(total=len(self.plan.cases), initial=skipped, unit="case", file=sys.stderr,
                        dynamic_ncols=True, desc="sweep")

    def finished(self, records: list, by_name: dict) -> None:
        for r in records:
            c = by_name[r["name"]]
            self.recs[c.name] = r
            self.rows[c.name] = case_row(self.plan, c, r)
        self.write(force=False)
        if self.bar is not None:
            done = sum(1 for r in self.recs.values() if r is not None and r.get("status") == DONE)
            bad = sum(1 for r in self.recs.values() if r is not None and r.get("status") in (BLOWUP, ERROR))
            self.bar.set_postfix_str(f"{done} done, {bad} failed", refresh=False)
            self.bar.update(len(records))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        self.write()


def _submit_all(cl, plan: Plan, tasks: list, arch: str, watch: _Progress, progress: bool, skipped: int) -> None:
    """Every task to the cluster, each result recorded as it comes (a task that failed as a whole:
    an error record for each of its cases)."""
    by_name = {c.name: c for c in plan.cases}
    out_abs = str(plan.out.resolve())
    futures = []
    try:
        token = hashlib.sha256(f"{out_abs}{time.time_ns()}{os.getpid()}".encode()).hexdigest()[:10]
        for cs in tasks:
            fut = cl.submit(run_task, out_abs, [c.task() for c in cs], arch, plan.checkpoint_every,
                            key=f"taichirod-case-{cs[0].name[:60]}-{token}", pure=False)
            futures.append((fut, cs))
        fut_cases = {f.key: cs for f, cs in futures}
        if progress:
            watch.start_bar(skipped)
        for fut in distributed().as_completed([f for f, _ in futures]):
            cs = fut_cases[fut.key]
            try:
                res = fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker, unpicklable, ...: recorded
                reason = f"{type(exc).__name__}: {one_line(exc)}"
                res = [_make_record(c.task(), ERROR, 1, reason, math.nan, len(cs)) for c in cs]
                for r in res:
                    r["worker"] = ""
                    _write_record(plan.out, r)
            watch.finished(res, by_name)
    except KeyboardInterrupt:
        for f, _ in futures:
            f.cancel()
        raise


def run_plan(plan: Plan, workers: int | None = None, scheduler: str | None = None, batch: int = 1,
             arch: str = "cpu", force: bool = False, progress: bool = True, client=None,
             wait_for_workers_s: float = 120.0) -> tuple[list, dict]:
    """Run a validated plan; returns (rows, counts)."""
    _check_run_args(workers, scheduler, batch, arch)
    check_folder(plan, force)
    recs: dict[str, dict | None] = {}
    todo = []
    for c in plan.cases:
        _, rec = (("fresh", None) if force else case_state(plan.out, c.task()))
        recs[c.name] = rec
        if rec is None:
            todo.append(c)
    skipped = len(plan.cases) - len(todo)
    wall0 = time.perf_counter()
    cl, cluster, owned = _open(plan, todo, workers, scheduler, batch, force, client, wait_for_workers_s)
    watch = _Progress(plan, recs)
    watch.write()
    if todo:
        try:
            _submit_all(cl, plan, _tasks(plan, todo, int(batch)), arch, watch, progress, skipped)
        finally:
            watch.close()
            _close(cl, cluster, owned)
    counts = {"cases": len(plan.cases), "skipped": skipped, "wall_s": time.perf_counter() - wall0}
    for s in (DONE, BLOWUP, ERROR, PENDING):
        counts[s] = sum(1 for r in watch.rows.values() if r["status"] == s)
    return watch.table(), counts


def sweep(scene, vary, *, zip: bool = False, out=None, workers: int | None = None, scheduler: str | None = None,
          client=None, batch: int = 1, arch: str = "cpu", sets: dict | None = None,
          checkpoint_every: int | None = None, force: bool = False, progress: bool = True):
    """Run a parameter sweep on Dask; returns the sweep table (DIR/sweep.csv) as a
    pandas DataFrame if pandas is installed, else a list of dicts.

    `scene`: a scene file or a `Scene`. `vary`: {key: values}, values a list or
    a VALUES string (`"1.5,1.6"`, `"1.5:2.0:11"`, `"0..99"`); several keys make
    the Cartesian product, `zip=True` pairs them. `sets`: fixed overrides.
    `out`: the sweep folder (default outputs/<name>_sweep). `workers`: size of
    the embedded LocalCluster (default `default_workers`: the CPU cores less
    one for the driver, at least 1, at most the number of tasks);
    `scheduler`: address of a running cluster; `client`: an existing
    distributed.Client. `batch`: up to this many cases of the same shapes per
    task, as one Ensemble. Running the same sweep again resumes it."""
    plan = plan_sweep(scene, vary, zip=zip, sets=sets, out=out, checkpoint_every=checkpoint_every)
    rows, _ = run_plan(plan, workers=workers, scheduler=scheduler, batch=batch, arch=arch, force=force,
                       progress=progress, client=client)
    return _as_table(rows)
