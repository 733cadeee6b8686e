"""The one way work runs in parallel: independent tasks (a module-level function and its
arguments), results in submission order, on local worker processes or on a Ray cluster.

Where the tasks run (`cluster`):
- None or "local": `jobs` spawned processes on this machine. Workers are spawned, not forked: a
  fresh interpreter inherits none of the parent's torch, MuJoCo or CasADi threads. `jobs = 1`
  runs every task in this process, one after another, with no pool.
- "ray": a Ray cluster: the one at $RAY_ADDRESS if set, else one already running on this machine
  (`ray start --head`), else a private one that lives as long as this process. `jobs` does not
  apply: every task is submitted at once, each reserves `cpus` CPUs (one by default), and the
  cluster runs as many at once as it has CPUs for.
- "ray://HOST:PORT": the Ray cluster behind that Ray client address (port 10001 by default).
The commands' `--cluster` option defaults to "ray" when $RAY_ADDRESS is set, else "local"
(`cli_cluster`); library calls run locally unless told otherwise, so a task that itself runs
tasks (a training that solves its library) stays on its worker. docs/cluster.md has the set-up.

A task's exception is re-raised in the caller when its result is read; the tasks still pending
are cancelled. On Ray a task whose worker process dies (killed, out of memory, its node lost) is
run again, up to `RAY_RETRIES` times; a task that raises is not. `validate` (its batches), the
plan library (its solves), `reproduce` (its commands) and `train --seeds` (its trainings) run
their work here.
"""

from __future__ import annotations

import contextlib
import importlib.util
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from spacecrawl.errors import SpacecrawlError

RAY_RETRIES = 3  # runs of a task after its first whose worker died, before the task counts as failed
NO_RAY = "--cluster ray needs the cluster extra: pip install 'spacecrawl[cluster]'"


def cli_cluster(option: str | None) -> str:
    """Where a command's tasks run: its --cluster option, else "ray" when $RAY_ADDRESS is set,
    else "local". A bad value, or Ray where it is not installed, fails here, before any work."""
    cluster = option or ("ray" if os.environ.get("RAY_ADDRESS") else "local")
    if cluster != "local":
        _ray_address(cluster)
        if importlib.util.find_spec("ray") is None:
            raise SpacecrawlError(NO_RAY)
    return cluster


def add_cluster_option(parser) -> None:
    """The --cluster option of every command that runs tasks."""
    parser.add_argument("--cluster", default=None, metavar="WHERE",
                        help="where the tasks run: local (worker processes here, --jobs of them), ray (the Ray "
                             "cluster at $RAY_ADDRESS, else a local one) or ray://HOST:PORT; default ray when "
                             "$RAY_ADDRESS is set, else local (docs/cluster.md)")


def run_tasks(fn: Callable[..., Any], tasks: Iterable[tuple], jobs: int = 1,
              on_done: Callable[[int, Any, float], None] | None = None,
              cluster: str | None = None, cpus: int = 1) -> Iterator[Any]:
    """fn(*task) for every task, on `jobs` local processes or on a Ray cluster (`cluster`, see
    above); yields the results in submission order, and calls on_done(index, result, elapsed_s) as
    each arrives (in that order). cpus: the cores a task reserves on Ray (a training's threads)."""
    if jobs < 1:
        raise SpacecrawlError(f"--jobs must be at least 1 (got {jobs})")
    tasks = list(tasks)
    if not tasks:
        return
    if cluster not in (None, "local"):
        yield from _on_ray(fn, tasks, _ray_address(cluster), on_done, cpus)
        return
    t0 = time.perf_counter()
    if jobs == 1 or len(tasks) <= 1:
        for i, task in enumerate(tasks):
            r = fn(*task)
            if on_done is not None:
                on_done(i, r, time.perf_counter() - t0)
            yield r
        return
    with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(fn, *task) for task in tasks]
        try:
            for i, fut in enumerate(futures):
                r = fut.result()
                if on_done is not None:
                    on_done(i, r, time.perf_counter() - t0)
                yield r
        finally:
            for fut in futures:
                fut.cancel()


def _ray_address(cluster: str) -> str | None:
    """ray.init's address for a --cluster value: None (Ray's own choice: $RAY_ADDRESS, else a
    cluster running here, else a new local one) for "ray", the client address for "ray://..."."""
    if cluster == "ray":
        return None
    if cluster.startswith("ray://") and len(cluster) > len("ray://"):
        return cluster
    raise SpacecrawlError(f"--cluster {cluster}: expected local, ray or ray://HOST:PORT")


def _on_ray(fn: Callable[..., Any], tasks: list[tuple], address: str | None,
            on_done: Callable[[int, Any, float], None] | None, cpus: int) -> Iterator[Any]:
    try:
        import ray
    except ModuleNotFoundError:
        raise SpacecrawlError(NO_RAY) from None
    from ray.exceptions import RayTaskError

    if not ray.is_initialized():
        try:
            ray.init(address=address, include_dashboard=False, logging_level="WARNING", log_to_driver=False)
        except ConnectionError as e:  # no cluster there, or a dead one that was not `ray stop`ped
            where = address or os.environ.get("RAY_ADDRESS") or "this machine's"
            raise SpacecrawlError(f"cannot reach the Ray cluster ({where}): {str(e).splitlines()[0]}") from None
    t0 = time.perf_counter()
    remote = ray.remote(num_cpus=cpus, max_retries=RAY_RETRIES, retry_exceptions=False)(fn)
    refs = [remote.remote(*task) for task in tasks]
    done = 0
    try:
        for i, ref in enumerate(refs):
            try:
                r = ray.get(ref)
            except RayTaskError as e:  # the task raised: its own exception, as on local workers
                if isinstance(e.cause, BaseException):
                    raise e.cause from e
                raise
            except ray.exceptions.RayError as e:  # its worker died more often than it is retried
                raise SpacecrawlError(f"task {i + 1} of {len(tasks)} ({fn.__name__}) did not finish on Ray "
                                      f"after {RAY_RETRIES + 1} tries: {type(e).__name__}") from e
            done += 1
            if on_done is not None:
                on_done(i, r, time.perf_counter() - t0)
            yield r
    finally:
        for ref in refs[done:]:  # after an error, or a caller that stopped reading
            with contextlib.suppress(Exception):  # finished meanwhile, or the connection is gone
                ray.cancel(ref)

def run_cli_logged(argv: list[str], log: str | Path) -> int:
    """`spacecrawl ARGV` with its output (both streams, native libraries' included) written to
    `log`; returns its exit status. The task `reproduce` runs on a worker."""
    from spacecrawl.cli import main

    with open(log, "w") as fh, _redirected(fh):
        try:
            return int(main(argv) or 0)
        except SystemExit as e:  # argparse
            return int(e.code or 0)
        except Exception as e:  # noqa: BLE001  a failed command is reported by its exit status and log
            print(f"error: {type(e).__name__}: {e}", flush=True)
            return 1


@contextlib.contextmanager
def _redirected(fh):
    """Point file descriptors 1 and 2 (and sys.stdout/stderr) at fh for the block: IPOPT and
    MuJoCo print from C."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    os.dup2(fh.fileno(), 1)
    os.dup2(fh.fileno(), 2)
    old = sys.stdout, sys.stderr
    sys.stdout = sys.stderr = fh
    try:
        yield
    finally:
        fh.flush()
        sys.stdout, sys.stderr = old
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        os.close(saved[0])
        os.close(saved[1])
