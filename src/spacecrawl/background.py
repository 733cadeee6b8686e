"""Work that runs beside the main process in a forked child: writing a solver-cache entry while
IPOPT solves, drawing half of a plan's figures while the parent draws the other half.

CasADi and matplotlib hold the GIL in their calls, so a thread would not overlap them; a forked
child does, on the second core, with no pickling (it inherits the parent's objects). A child only
writes files and reports nothing back but its exit status. Every child is waited for before the
process exits (atexit), so a finished command has finished its files. Where fork is not available
the work runs in the caller, as before.
"""

from __future__ import annotations

import atexit
import os
import sys
from typing import Callable

_children: list[int] = []


def can_fork() -> bool:
    return hasattr(os, "fork")


def start(job: Callable[[], object]) -> int | None:
    """Run job in a forked child and return its pid; where fork is unavailable, run it here and
    return None. The child exits with status 1 on any exception (its job is an optimization or
    writes files the parent checks), never running the parent's cleanup."""
    if not can_fork():
        job()
        return None
    sys.stdout.flush()  # a child must not inherit (and later repeat) buffered output
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:  # the child
        code = 0
        try:
            job()
        except BaseException:  # noqa: BLE001 - reported through the exit status only
            code = 1
        finally:
            os._exit(code)
    _children.append(pid)
    return pid


def wait(pids: list[int | None] | None = None) -> list[int]:
    """Wait for the given children (default: every child started so far); returns their exit
    statuses (0 = done)."""
    todo = list(_children) if pids is None else [p for p in pids if p in _children]
    codes = []
    for pid in todo:
        _children.remove(pid)
        try:
            _, status = os.waitpid(pid, 0)
        except ChildProcessError:  # already reaped
            continue
        codes.append(os.waitstatus_to_exitcode(status))
    return codes


atexit.register(wait)
