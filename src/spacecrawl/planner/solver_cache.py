"""On-disk cache of the NLP's derivative functions, off unless SPACECRAWL_CACHE_DIR names a
directory: since the derivatives are built per piece (planner/derivatives.py) they build faster
than CasADi deserializes them (case1-x 1.4-1.7 s against 1.9-2.0 s, crawl-3m 3.7-4.0 s against
4.7 s, docs/decisions.md "First-plan overheads"), so a cache entry no longer pays for itself.

An entry holds IPOPT's gradient, constraint Jacobian and Lagrangian Hessian (CasADi functions,
serialized and gzip-compressed, about 13 MB for case1-x). It is keyed by the problem structure (the
scenario without its start and goal poses) and the versions of spacecrawl and CasADi, and carries a
SHA-256 of every payload: a truncated, corrupt or foreign file is deleted and rebuilt, never
deserialized. Entries live in $SPACECRAWL_CACHE_DIR/solvers, are written by a child process beside
the solve (store_in_background), and the least recently used beyond MAX_ENTRIES are removed.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import os
import tempfile
import time
from functools import lru_cache
from pathlib import Path
from typing import Any

import casadi as ca

import spacecrawl
from spacecrawl import background

CACHE_ENV = "SPACECRAWL_CACHE_DIR"
FORMAT = 2  # bump when the stored content changes meaning
MAX_ENTRIES = 16  # about 0.5 GB of the largest structures planned so far
GZIP_LEVEL = 1  # 7x smaller than raw at 1 s per 130 MB; higher levels gain little on this text

_writing: dict[str, int] = {}  # key -> pid of the child writing that entry (store_in_background)


def cache_dir() -> Path | None:
    """Where entries live, or None when caching is off (the default)."""
    root = os.environ.get(CACHE_ENV)
    if root is None or root.strip().lower() in ("off", "0", "none", ""):
        return None
    return Path(root) / "solvers"


def entry_key(structure: str, model: Any) -> str:
    """Hash of everything that could change what the functions compute: the structure, the
    robot's centroidal model (its numbers are constants inside the functions), the source of the
    modules that write the problem, and the package versions."""
    h = hashlib.sha256(f"{FORMAT}|{spacecrawl.__version__}|{ca.__version__}|{structure}".encode())
    for name, value in sorted(vars(model).items()):
        h.update(name.encode() + repr(value).encode() if not hasattr(value, "tobytes") else value.tobytes())
    h.update(_source_digest().encode())
    return h.hexdigest()[:32]


@lru_cache(maxsize=1)
def _source_digest() -> str:
    """The planner's, the surface's and the centroidal model's source: an edited constraint must
    not meet a cached Hessian of the old one."""
    pkg = Path(spacecrawl.__file__).parent
    files = sorted((pkg / "planner").rglob("*.py")) + [pkg / "surface.py", pkg / "robot" / "centroidal.py"]
    h = hashlib.sha256()
    for f in files:
        h.update(f.read_bytes())
    return h.hexdigest()


def _path(key: str) -> Path | None:
    d = cache_dir()
    return None if d is None else d / f"{key}.casadi.gz"


def load(key: str) -> dict[str, Any] | None:
    """The cached functions for `key`, or None (missing, stale or corrupt: a bad file is removed)."""
    path = _path(key)
    if path is None:
        return None
    if key in _writing:  # this process is still writing the entry
        background.wait([_writing.pop(key)])
    if not path.is_file():
        return None
    try:
        with gzip.open(path, "rt", encoding="ascii") as fh:
            header = json.loads(fh.readline())
            if header.get("format") != FORMAT or header.get("key") != key:
                raise ValueError("foreign entry")
            out = {}
            for name in header["names"]:
                payload = fh.readline().rstrip("\n")
                if hashlib.sha256(payload.encode()).hexdigest() != header["sha256"][name]:
                    raise ValueError(f"checksum mismatch in {name}")
                out[name] = ca.Function.deserialize(payload)
        os.utime(path)  # least recently used order for eviction
        return out
    except Exception:  # noqa: BLE001 - any unreadable entry is rebuilt, never trusted
        path.unlink(missing_ok=True)
        return None


def store(key: str, functions: dict[str, Any]) -> Path | None:
    """Write an entry atomically (a temporary file renamed into place); returns its path, or None
    when caching is off or the directory is not writable (the cache is an optimization only)."""
    path = _path(key)
    if path is None or not functions:
        return None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        payloads = {name: fn.serialize() for name, fn in functions.items()}
        header = {"format": FORMAT, "key": key, "names": list(payloads),
                  "sha256": {n: hashlib.sha256(p.encode()).hexdigest() for n, p in payloads.items()}}
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", compresslevel=GZIP_LEVEL) as fh:
            fh.write((json.dumps(header) + "\n").encode("ascii"))
            for p in payloads.values():
                fh.write(p.encode("ascii") + b"\n")
        os.replace(tmp, path)
        _evict(path.parent)
        return path
    except OSError:
        return None


def store_in_background(key: str, functions: dict[str, Any]) -> None:
    """store() in a forked child (background.py), so that serializing (about 3 s for case1-x, in
    CasADi, holding the GIL) runs on the second core while IPOPT solves on the first."""
    if _path(key) is None or not functions:
        return
    pid = background.start(lambda: store(key, functions))
    if pid is not None:
        _writing[key] = pid


def wait() -> None:
    """Wait until every entry this process started writing is on disk."""
    background.wait(list(_writing.values()))
    _writing.clear()


def _evict(d: Path) -> None:
    for tmp in d.glob("*.tmp"):  # left by a process that died while writing
        if time.time() - tmp.stat().st_mtime > 3600:
            tmp.unlink(missing_ok=True)
    entries = sorted(d.glob("*.casadi.gz"), key=lambda p: p.stat().st_mtime, reverse=True)
    for p in entries[MAX_ENTRIES:]:
        p.unlink(missing_ok=True)
