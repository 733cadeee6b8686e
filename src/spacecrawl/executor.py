"""The one way work runs in parallel processes: independent tasks (a module-level function and its
arguments) on `jobs` worker processes, results in submission order.

Workers are spawned, not forked: a fresh interpreter inherits none of the parent's torch, MuJoCo
or CasADi threads. `jobs = 1` runs every task in this process, one after another, with no pool.
A task's exception is re-raised in the parent when its result is read; the tasks still pending
are cancelled. `validate` (its batches), the plan library (its solves) and `reproduce` (its
commands) run their work here.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

from spacecrawl.errors import SpacecrawlError


def run_tasks(fn: Callable[..., Any], tasks: Iterable[tuple], jobs: int = 1,
              on_done: Callable[[int, Any, float], None] | None = None) -> Iterator[Any]:
    """fn(*task) for every task, on `jobs` processes; yields the results in submission order, and
    calls on_done(index, result, elapsed_s) as each arrives (in that order)."""
    if jobs < 1:
        raise SpacecrawlError(f"--jobs must be at least 1 (got {jobs})")
    tasks = list(tasks)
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
