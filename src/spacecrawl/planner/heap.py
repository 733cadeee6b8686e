"""glibc's allocator told to keep IPOPT's linear-algebra memory between iterations.

MUMPS allocates its factorization workspace (megabytes) afresh at every IPOPT iteration and frees
it after. With glibc's defaults, a block that large is a fresh `mmap`, unmapped when freed, so
every iteration page-faults its workspace back in, zero-filled by the kernel. Measured on the
staged case1-x solve (one thread): page faults 180k -> 16k, system time 0.55 -> 0.06-0.10 s, about
0.5 s of its ~4 s (docs/decisions.md, "First-plan overheads"). While `kept()` is active,
large blocks come from the heap and freed memory stays in it; afterwards the defaults return and
the heap is trimmed, so the rest of the process (a training that planned its library) allocates as
before. Elsewhere than glibc this does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from contextlib import contextmanager
from typing import Iterator

# mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_KEEP = 256 << 20  # bytes: blocks below this come from the heap; the heap keeps up to twice this free
_DEFAULT = 128 << 10  # glibc's initial mmap and trim thresholds


def _libc():
    try:
        lib = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return lib if hasattr(lib, "mallopt") and hasattr(lib, "malloc_trim") else None
    except OSError:
        return None


_LIBC = _libc()


@contextmanager
def kept() -> Iterator[None]:
    """Raise the mmap and trim thresholds for the duration (an IPOPT call)."""
    if _LIBC is None:
        yield
        return
    _LIBC.mallopt(_M_MMAP_THRESHOLD, _KEEP)
    _LIBC.mallopt(_M_TRIM_THRESHOLD, 2 * _KEEP)
    try:
        yield
    finally:
        _LIBC.mallopt(_M_MMAP_THRESHOLD, _DEFAULT)
        _LIBC.mallopt(_M_TRIM_THRESHOLD, _DEFAULT)
        _LIBC.malloc_trim(0)
