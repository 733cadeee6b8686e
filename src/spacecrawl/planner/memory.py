"""Plan memory: every solved plan's NLP solution, remembered under its problem structure with its
start and goal, so that a new plan near a known one starts from it (a warm start) instead of
from the crawl guess ("memory of motion").

Where: $SPACECRAWL_CACHE_DIR/plan_memory, else the user's cache folder ($XDG_CACHE_HOME or
~/.cache)/spacecrawl/plan_memory; SPACECRAWL_CACHE_DIR=off turns it off. The solutions of the
built-in scenarios ship in the package (planner/memory_shipped/), so a fresh install already has
neighbours. An entry is one small .npz (the solution x and its multipliers, the poses, the cost),
written atomically; it is keyed by the structure (the scenario without its poses, and the robot's
centroidal model), so a remembered solution can only ever be an initial point of the same NLP:
nothing in the memory changes a plan's structure. A corrupt or mismatched entry is skipped with
one line.

Distance between two problems of one structure: |d start_pos| + |d goal_pos| (m) plus
ROT_M_PER_RAD times (|d start_euler| + |d goal_euler|) (rad), the Euclidean norms of the
differences. A rotation of 0.25 rad counts as 10 cm: about what it moves the EEs of the
reference robot, whose hips sit ~0.4 m from the body's centre. How far a neighbour may be, and
how it is moved to the new poses before the warm start: planner/solve.py (MEMORY_MAX_DISTANCE) and
planner/retarget.py.
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spacecrawl.paths import CACHE_ENV, user_cache  # noqa: F401  CACHE_ENV: the variable's name, for callers

FORMAT = 1  # bump when an entry's content changes meaning
ROT_M_PER_RAD = 0.4  # m of distance per rad of pose difference (see the module docstring)
MAX_ENTRIES = 64  # per structure; the oldest beyond it are removed
SHIPPED = Path(__file__).resolve().parent / "memory_shipped"


def memory_dirs() -> list[Path]:
    """Where entries are read from: the user's memory (written), then the shipped one; [] when off."""
    root = user_cache()
    return [] if root is None else [root / "plan_memory", SHIPPED]


def structure_digest(structure: str, model: Any) -> str:
    """Hash of the structure key and the robot's centroidal model (its numbers are constants of the NLP)."""
    h = hashlib.sha256(f"{FORMAT}|{structure}".encode())
    for name, value in sorted(vars(model).items()):
        h.update(name.encode() + (value.tobytes() if hasattr(value, "tobytes") else repr(value).encode()))
    return h.hexdigest()[:24]


@dataclass
class Entry:
    path: Path
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    poses: np.ndarray  # (4, 3): start_pos, start_euler, goal_pos, goal_euler
    cost: float
    scenario: str


def poses_of(sc) -> np.ndarray:
    return np.array([sc.start_pos, sc.start_euler, sc.goal_pos, sc.goal_euler], float)


def distance(a: np.ndarray, b: np.ndarray) -> float:
    """The distance of the module docstring between two (4, 3) pose sets."""
    d = np.linalg.norm(np.asarray(a, float) - np.asarray(b, float), axis=-1)
    return float(d[0] + d[2] + ROT_M_PER_RAD * (d[1] + d[3]))


def remember(digest: str, sc, x: np.ndarray, lam_x: np.ndarray, lam_g: np.ndarray, cost: float) -> Path | None:
    """Store a solution in the user's memory (atomically); None when the memory is off or not
    writable (a plan never fails for its memory)."""
    dirs = memory_dirs()
    if not dirs:
        return None
    d = dirs[0] / digest
    poses = poses_of(sc)
    name = hashlib.sha256(poses.tobytes()).hexdigest()[:16] + ".npz"
    try:
        d.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=d, suffix=".tmp", delete=False) as f:
            np.savez_compressed(f, x=x, lam_x=lam_x, lam_g=lam_g, poses=poses, cost=np.array(cost),
                     scenario=np.array(str(sc.name)), format=np.array(FORMAT))
        os.replace(f.name, d / name)
        old = sorted(d.glob("*.npz"), key=lambda p: p.stat().st_mtime)[:-MAX_ENTRIES]
        for p in old:
            p.unlink(missing_ok=True)
        return d / name
    except OSError as e:
        print(f"note: plan memory not written ({e.strerror or e})", file=sys.stderr)
        return None


def _load(path: Path, n_x: int, n_g: int) -> Entry | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            e = Entry(path, z["x"], z["lam_x"], z["lam_g"], z["poses"], float(z["cost"]), str(z["scenario"]))
            fmt = int(z["format"])
    except Exception as err:  # noqa: BLE001  a corrupt file of any kind: skipped, never fatal
        print(f"note: plan memory entry {path} is unreadable ({type(err).__name__}); ignored", file=sys.stderr)
        return None
    if fmt != FORMAT or e.x.shape != (n_x,) or e.lam_x.shape != (n_x,) or e.lam_g.shape != (n_g,) \
            or e.poses.shape != (4, 3) or not all(np.isfinite(a).all() for a in (e.x, e.lam_x, e.lam_g)):
        print(f"note: plan memory entry {path} does not match this problem; ignored", file=sys.stderr)
        return None
    return e


def nearest(digest: str, sc, n_x: int, n_g: int) -> tuple[Entry, float] | None:
    """The remembered solution of this structure nearest to sc's poses, and its distance."""
    target, best = poses_of(sc), None
    for root in memory_dirs():
        for path in sorted((root / digest).glob("*.npz")):
            try:
                with np.load(path, allow_pickle=False) as z:
                    dist = distance(z["poses"], target)
            except Exception as err:  # noqa: BLE001  a corrupt file of any kind: skipped, never fatal
                print(f"note: plan memory entry {path} is unreadable ({type(err).__name__}); ignored", file=sys.stderr)
                continue
            if best is None or dist < best[1]:
                best = (path, dist)
    if best is None:
        return None
    e = _load(best[0], n_x, n_g)
    return None if e is None else (e, distance(e.poses, target))


def ship_builtin(names: list[str] | None = None) -> list[Path]:
    """Solve the built-in scenarios cold and write their solutions into the package's shipped
    memory (`python -m spacecrawl.planner.memory`, run when the planner's formulation changes)."""
    from spacecrawl import config_dir
    from spacecrawl.planner.scenario import load_scenario
    from spacecrawl.planner.solve import _memory_digest, solve

    names = names or sorted(p.stem for p in (config_dir() / "scenarios").glob("*.toml"))
    written = []
    for name in names:
        sc = load_scenario(name)
        sc = sc.with_changes(print_level=0)
        r = solve(sc, memory=False)
        if not r.success:
            raise SystemExit(f"{name}: {r.status}; not shipped")
        digest, _, _ = _memory_digest(sc)
        d = SHIPPED / digest
        d.mkdir(parents=True, exist_ok=True)
        path = d / f"{name}.npz"
        np.savez_compressed(path, x=r.x, lam_x=r.lam_x, lam_g=r.lam_g, poses=poses_of(sc), cost=np.array(r.cost),
                            scenario=np.array(name), format=np.array(FORMAT))
        print(f"{name}: cost {r.cost:.6g}, {r.iterations} iterations -> {path} ({path.stat().st_size // 1024} KB)")
        written.append(path)
    return written


if __name__ == "__main__":
    ship_builtin(sys.argv[1:] or None)
