"""Output folders: checked before any work starts, so that a bad --out fails in a second, not after
a solve or a simulation, and never replaces a file that is already there."""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from pathlib import Path

from spacecrawl.errors import SpacecrawlError

CACHE_ENV = "SPACECRAWL_CACHE_DIR"


def user_cache() -> Path | None:
    """spacecrawl's folder in the user's cache: $SPACECRAWL_CACHE_DIR, else ($XDG_CACHE_HOME or
    ~/.cache)/spacecrawl; None when SPACECRAWL_CACHE_DIR is off (off, 0, none or empty)."""
    root = os.environ.get(CACHE_ENV)
    if root is not None and root.strip().lower() in ("off", "0", "none", ""):
        return None
    if root is None:
        return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "spacecrawl"
    return Path(root)


def prepare_out_dir(path: str | Path, flag: str = "--out") -> Path:
    """Create the output directory (parents too) or fail with one line: the path is an existing
    file, or the directory cannot be created or written."""
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise SpacecrawlError(f"{flag} {d} is an existing file, not a directory (nothing was written)")
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SpacecrawlError(f"cannot create {flag} directory {d}: {e.strerror}") from None
    if not os.access(d, os.W_OK | os.X_OK):
        raise SpacecrawlError(f"{flag} directory {d} is not writable")
    return d


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary name beside `path` (same folder: the same filesystem) for the block to write;
    renamed onto `path` when the block succeeds, removed when it fails. A process killed while it
    writes leaves only a `*.part` file, never a truncated `path`: the plan library, `reproduce
    --reuse` and a retried cluster task take an existing result file as finished. The name is
    unique, so two writers of the same result (a task retried while its first run still writes)
    do not mix their bytes."""
    path = Path(path)
    tmp = path.with_name(f"{path.name}.{uuid.uuid4().hex[:12]}.part")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_atomic(path: str | Path, text: str) -> Path:
    """path.write_text(text), atomically (atomic_path)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)
