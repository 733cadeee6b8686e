"""A one-line progress display of an IPOPT solve: iteration, objective, infeasibility, elapsed time.

It is IPOPT's iteration callback (a CasADi Callback), attached to every solver when it is built and
switched on per solve, so one cached solver serves both quiet and displayed solves. On a terminal
the line is rewritten in place; in a log (not a terminal) one line per stage is written at its end.
"""

from __future__ import annotations

import sys
import time

import casadi as ca
import numpy as np


class IterationProgress(ca.Callback):
    def __init__(self, n_x: int, n_g: int):
        ca.Callback.__init__(self)
        self.n_x, self.n_g = n_x, n_g
        self.enabled = False
        self.label = ""
        self.lbg = self.ubg = np.zeros(n_g)
        self.t0 = 0.0
        self.iteration = 0
        self.last = ""
        self.construct("progress", {})

    # -- the Callback contract: the NLP solver's outputs in, a 0 (continue) out -------------------
    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.n_x)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.n_g)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        if self.enabled:
            self.iteration += 1
            names = [ca.nlpsol_out(i) for i in range(ca.nlpsol_n_out())]
            f = float(arg[names.index("f")])
            g = np.array(arg[names.index("g")]).ravel()
            infeas = float(np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0).max(initial=0.0))
            self.last = (f"  {self.label}: iteration {self.iteration:3d} | objective {f:.6g} | "
                         f"infeasibility {infeas:.1e} | {time.perf_counter() - self.t0:.1f} s")
            if sys.stderr.isatty():
                sys.stderr.write("\r" + self.last.ljust(100))
                sys.stderr.flush()
        return [0]

    # -- per solve ------------------------------------------------------------------------------
    def start(self, label: str, lbg: np.ndarray, ubg: np.ndarray, enabled: bool) -> None:
        self.enabled, self.label, self.lbg, self.ubg = enabled, label, lbg, ubg
        self.t0, self.iteration, self.last = time.perf_counter(), 0, ""

    def finish(self) -> None:
        if self.enabled and self.last:
            sys.stderr.write(("\r" if sys.stderr.isatty() else "") + self.last.ljust(100) + "\n")
            sys.stderr.flush()
        self.enabled = False
