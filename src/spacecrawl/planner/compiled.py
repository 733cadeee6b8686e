"""Compiled problem structures: one structure's NLP functions (objective, constraints, IPOPT's
gradient, Jacobian and Lagrangian Hessian, the spline packer, the lift and the row times) written
as C by CasADi, compiled to a shared library by the system C compiler, and kept in the user's
cache with the numbers a solve needs beside them (constraint bounds and families, the lifted
blocks' layout). A fresh process that plans a known structure loads the library in milliseconds
and lays out only the variables (formulation.build(layout_only=True)) instead of building the
symbolic problem and differentiating it (seconds).

An entry is built once per structure, after the first plan that builds the structure symbolically,
by a detached low-priority child process (`python -m spacecrawl.planner.compiled`): generating
the code and compiling it takes minutes of one core (case1-x: ~15 s of code generation, ~3 min
of `cc -O0`), so no plan waits for it. Where: $SPACECRAWL_CACHE_DIR/compiled, else the user's
cache folder ($XDG_CACHE_HOME or ~/.cache)/spacecrawl/compiled; SPACECRAWL_CACHE_DIR=off, or no
C compiler (`cc`, or $CC), turns it off. The key hashes the structure, the robot's centroidal
model, the planner's source and the CasADi version, so an edited constraint never meets a
library of the old one; an entry whose numbers do not match the layout, or that fails to load,
is ignored with one line and removed.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

import spacecrawl
from spacecrawl.paths import CACHE_ENV, user_cache  # noqa: F401  CACHE_ENV: the variable's name, for callers
from spacecrawl.planner.nlp import Block

FORMAT = 1  # bump when an entry's content changes meaning
LIBRARY = "functions.so"
META = "meta.npz"
# the library's functions: IPOPT's three derivative functions under nlpsol's names, then the rest
FUNCTIONS = ("nlp_grad_f", "nlp_jac_g", "nlp_hess_l", "f", "g", "pack", "lift", "row_times")
CFLAGS = ("-O0", "-fPIC", "-shared")  # -O0: case1-x compiles in ~3 min (-O1: beyond 10 min), and runs
# IPOPT's evaluations faster than CasADi's virtual machine already
# the modules whose source writes the problem's functions (with constraints/, costs/, variables/):
# an edit to any of them changes the key; the solver driver, the memory and this module do not
PROBLEM_MODULES = ("formulation", "nlp", "splines", "derivatives", "kinematics", "timing", "scenario")
STALE_BUILD_S = 3600.0  # a build lock older than this belongs to a child that died


def cache_dir() -> Path | None:
    """Where entries live, or None when the cache is off."""
    root = user_cache()
    return None if root is None else root / "compiled"


def compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "cc"))


def entry_key(structure: str, model: Any) -> str:
    """Hash of everything that could change what the functions compute: the structure, the
    robot's centroidal model (its numbers are constants inside the functions), the source of the
    modules that write the problem, and the versions."""
    from spacecrawl.planner.memory import structure_digest

    text = f"{FORMAT}|{spacecrawl.__version__}|{ca.__version__}|{structure_digest(structure, model)}|{_source_digest()}"
    return hashlib.sha256(text.encode()).hexdigest()[:32]


@lru_cache(maxsize=1)
def _source_digest() -> str:
    pkg = Path(spacecrawl.__file__).parent
    planner = pkg / "planner"
    files = sorted([*(planner / "constraints").glob("*.py"), *(planner / "costs").glob("*.py"),
                    *(planner / "variables").glob("*.py"), *(planner / f"{m}.py" for m in PROBLEM_MODULES)])
    files += [pkg / "surface.py", pkg / "robot" / "centroidal.py"]
    h = hashlib.sha256()
    for f in files:
        h.update(f.read_bytes())
    return h.hexdigest()


@dataclass
class Entry:
    """A loaded library: CasADi functions (the objective and constraints differentiable through
    the library's own derivatives) and the numbers of meta.npz."""
    functions: dict[str, Any]
    n_x: int
    n_g: int
    lbg: np.ndarray
    ubg: np.ndarray
    g_names: list[tuple[str, int, int]]
    lifted: list[tuple[str, int, tuple[int, ...]]]  # (block, offset, shape)
    pack_names: list[str]


def load(key: str) -> Entry | None:
    """The entry for `key`, or None (missing, still being built, or unusable: then removed)."""
    d = cache_dir()
    if d is None or not (d / key / META).is_file():
        return None
    try:
        with np.load(d / key / META, allow_pickle=False) as z:
            if int(z["format"]) != FORMAT or str(z["key"]) != key:
                raise ValueError("a foreign entry")
            fam, first, n = z["g_family"], z["g_first"], z["g_rows"]
            lifted = [(str(b), int(o), tuple(int(v) for v in s[s >= 0]))
                      for b, o, s in zip(z["lifted_block"], z["lifted_offset"], z["lifted_shape"])]
            e = Entry({}, int(z["n_x"]), int(z["n_g"]), z["lbg"].copy(), z["ubg"].copy(),
                      [(str(a), int(b), int(c)) for a, b, c in zip(fam, first, n)], lifted,
                      [str(s) for s in z["pack_names"]])
        lib = str(d / key / LIBRARY)
        ext = {name: ca.external(name, lib) for name in FUNCTIONS}
    except Exception as err:  # noqa: BLE001  any unusable entry: ignored, removed, rebuilt later
        print(f"note: compiled structure {d / key} is unusable ({type(err).__name__}); ignored", file=sys.stderr)
        remove(key)
        return None
    e.functions = {**ext, **_differentiable(ext, e.n_x, e.n_g)}
    return e


def remove(key: str) -> None:
    d = cache_dir()
    if d is not None:
        shutil.rmtree(d / key, ignore_errors=True)


def _differentiable(ext: dict[str, Any], n_x: int, n_g: int) -> dict[str, Any]:
    """f and g as functions whose Jacobians are the library's gradient and constraint Jacobian:
    nlpsol differentiates its problem's expressions once where it is built (for the multipliers),
    and a library function alone has no derivatives."""
    X, F, G, P = ca.MX.sym("x", n_x), ca.MX.sym("f"), ca.MX.sym("g", n_g), ca.MX(0, 1)
    jac_f = ca.Function("jac_f_compiled", [X, F], [ext["nlp_grad_f"](X, P)[1].T])
    jac_g = ca.Function("jac_g_compiled", [X, G], [ext["nlp_jac_g"](X, P)[1]])
    opts = {"jac_penalty": 0, "never_inline": True}  # reverse sweeps through the Jacobian
    return {"f": ca.Function("f_compiled", [X], [ext["f"](X)], {**opts, "custom_jacobian": jac_f}),
            "g": ca.Function("g_compiled", [X], [ext["g"](X)], {**opts, "custom_jacobian": jac_g})}


def restore(prob: Any, e: Entry) -> None:
    """Give a layout-only Problem (formulation.build(layout_only=True)) the numbers of the full
    one from the entry: the lifted blocks after its variables, the constraint bounds and families.
    Raises ValueError when the layout does not match the entry's."""
    first = e.lifted[0][1] if e.lifted else e.n_x
    if prob.n_x != first:
        raise ValueError(f"{prob.n_x} laid-out variables where the entry's lifted blocks start at {first}")
    for name, offset, shape in e.lifted:
        n = int(np.prod(shape))
        prob.blocks[name] = Block(name, offset, shape)
        prob.x0.append(np.zeros(n))
        prob.lbx.append(np.full(n, -np.inf))
        prob.ubx.append(np.full(n, np.inf))
        prob.lifted.append((name, None))  # the defining expression is the library's `lift`
        prob.n_x += n
    if prob.n_x != e.n_x:
        raise ValueError(f"{prob.n_x} variables where the entry has {e.n_x}")
    prob.lbg, prob.ubg, prob.g_names, prob.n_g = [e.lbg], [e.ubg], list(e.g_names), e.n_g


def build_in_background(key: str, sc: Any) -> bool:
    """Start the detached child that compiles sc's structure under `key`, unless the cache is off,
    there is no compiler, the entry exists or another process is building it. Returns whether a
    child was started."""
    d = cache_dir()
    if d is None or compiler() is None or (d / key / META).is_file():
        return False
    lock = d / f"{key}.building"
    try:
        d.mkdir(parents=True, exist_ok=True)
        if any(time.time() - p.stat().st_mtime < STALE_BUILD_S for p in d.glob("*.building")):
            return False  # one build at a time: each takes a core for minutes
        lock.write_text(str(os.getpid()))
        with tempfile.NamedTemporaryFile(dir=d, suffix=".scenario", delete=False) as f:
            pickle.dump(sc, f)
        log = open(d / f"{key}.log", "w")  # noqa: SIM115  handed to the child
    except OSError:
        return False
    with log:
        subprocess.Popen([sys.executable, "-m", "spacecrawl.planner.compiled", key, f.name], stdin=subprocess.DEVNULL,
                         stdout=log, stderr=subprocess.STDOUT, start_new_session=True, cwd=d)
    return True


def write(key: str, comp: Any) -> Path:
    """Generate, compile and check the library of a symbolically compiled structure (solve.Compiled),
    and move the entry into place whole."""
    d, cc = cache_dir(), compiler()
    if d is None or cc is None:
        raise RuntimeError("the compiled cache is off" if d is None else "no C compiler (cc, or $CC)")
    prob = comp.form.prob
    d.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=d, prefix=f"{key}.tmp"))
    try:
        fns = {"nlp_grad_f": comp.derivatives["grad_f"], "nlp_jac_g": comp.derivatives["jac_g"],
               "nlp_hess_l": comp.derivatives["hess_lag"], "f": comp.mx.f_fn, "g": comp.g_fn, "pack": comp.pack,
               "lift": comp.lift_fn, "row_times": prob.row_time_function()}
        t0 = time.perf_counter()
        gen = ca.CodeGenerator("functions.c", {"with_header": False})
        for name in FUNCTIONS:
            assert fns[name].name() == name, f"{fns[name].name()} generated as {name}"
            gen.add(fns[name])
        gen.generate(str(tmp) + os.sep)
        print(f"generated {(tmp / 'functions.c').stat().st_size / 1e6:.1f} MB of C in {time.perf_counter() - t0:.1f} s",
              flush=True)
        t0 = time.perf_counter()
        subprocess.run([cc, *CFLAGS, "functions.c", "-o", LIBRARY, "-lm"], cwd=tmp, check=True)
        print(f"compiled in {time.perf_counter() - t0:.1f} s", flush=True)
        (tmp / "functions.c").unlink()
        shapes = [b.shape for b in (prob.blocks[name] for name, _ in prob.lifted)]
        width = max((len(s) for s in shapes), default=1)
        np.savez(tmp / META, format=np.array(FORMAT), key=np.array(key), n_x=np.array(prob.n_x),
                 n_g=np.array(prob.n_g), lbg=prob.arrays()["lbg"], ubg=prob.arrays()["ubg"],
                 g_family=np.array([f for f, _, _ in prob.g_names]), g_first=np.array([a for _, a, _ in prob.g_names]),
                 g_rows=np.array([n for _, _, n in prob.g_names]),
                 lifted_block=np.array([name for name, _ in prob.lifted], dtype=str),
                 lifted_offset=np.array([prob.blocks[name].offset for name, _ in prob.lifted], dtype=int),
                 lifted_shape=np.array([list(s) + [-1] * (width - len(s)) for s in shapes], dtype=int).reshape(-1, width),
                 pack_names=np.array(comp.pack_names))
        _check(tmp, fns, prob)
        os.replace(tmp, d / key)  # whole, or not at all
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return d / key


def _check(tmp: Path, fns: dict[str, Any], prob: Any) -> None:
    """The library's functions give the symbolic ones' values at the initial guess (to 1e-9)."""
    x = prob.complete(prob.arrays()["x0"])
    rng = np.random.default_rng(0)
    lam = rng.standard_normal(prob.n_g)
    for name in FUNCTIONS:
        ext = ca.external(name, str(tmp / LIBRARY))
        fn = fns[name]
        args = [x if i == 0 else (lam if fn.size1_in(i) == prob.n_g else np.ones(fn.size_in(i)))
                for i in range(fn.n_in())]
        for a, b in zip(ext.call(args), fn.call(args)):
            a, b = ca.DM(a), ca.DM(b)  # sparse: a Jacobian compared by its nonzeros
            if a.sparsity() != b.sparsity() or not np.allclose(np.array(a.nonzeros()), np.array(b.nonzeros()),
                                                               rtol=1e-9, atol=1e-9, equal_nan=True):
                raise RuntimeError(f"the compiled {name} differs from the symbolic one")


def main(argv: list[str]) -> int:
    """The child of build_in_background: KEY SCENARIO_PICKLE."""
    key, path = argv
    try:
        os.nice(10)
    except OSError:
        pass
    d = cache_dir()
    try:
        with open(path, "rb") as f:
            sc = pickle.load(f)  # written by build_in_background in this cache, read once
        os.unlink(path)
        from spacecrawl.planner import solve

        comp, _ = solve.compile_problem(sc, symbolic=True)
        print(f"wrote {write(key, comp)}", flush=True)
        return 0
    finally:
        if d is not None:
            (d / f"{key}.building").unlink(missing_ok=True)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
