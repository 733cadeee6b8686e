"""A small NLP container: named variable blocks, named constraint families, named weighted costs.

Every part of the formulation adds to one `Problem`; names given here are the labels used in
solver reports (worst violated constraint), the plan file and the plots.

A family is either an expression (`constrain`) or one small function applied to many samples of
plain variables (`constrain_sampled`): planner/derivatives.py differentiates the latter once per
function instead of once per sample. A cost term is likewise an expression or a `SampledSum`
(one function summed over samples: a quadrature over spline pieces).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np


@dataclass
class Block:
    name: str
    offset: int
    shape: tuple[int, ...]


@dataclass
class Sampled:
    """Rows fn(z_k), k = 0..K-1, in sample-major order from row `first`: z_k are plain decision
    variables (x[index[k, j]]) or constants (index -1, value const[k, j])."""
    family: str
    first: int
    fn: Any  # casadi Function of one (n_in,) vector -> (n_out,)
    index: np.ndarray  # (K, n_in) int
    const: np.ndarray  # (K, n_in)

    @property
    def rows(self) -> np.ndarray:
        return np.arange(self.first, self.first + self.index.shape[0] * self.fn.size1_out(0))


@dataclass
class SampledSum:
    """sum_k fn(inputs[:, k]): a cost term of one small scalar function at many samples."""
    fn: Any  # casadi Function of one (n_in,) vector -> scalar
    inputs: Any  # SX (n_in, K)

    def expr(self) -> Any:
        return ca.sum2(self.fn.map(self.inputs.size2())(self.inputs)) if self.inputs.size2() else ca.SX(0)


@dataclass
class Problem:
    x: list[Any] = field(default_factory=list)
    lbx: list[np.ndarray] = field(default_factory=list)
    ubx: list[np.ndarray] = field(default_factory=list)
    x0: list[np.ndarray] = field(default_factory=list)
    blocks: dict[str, Block] = field(default_factory=dict)
    g: list[Any] = field(default_factory=list)
    lbg: list[np.ndarray] = field(default_factory=list)
    ubg: list[np.ndarray] = field(default_factory=list)
    g_names: list[tuple[str, int, int]] = field(default_factory=list)  # (family, first row, rows)
    g_times: list[Any] = field(default_factory=list)  # per row: the time it samples (SX or number; NaN: none)
    costs: list[tuple[str, float, Any]] = field(default_factory=list)
    lifted: list[tuple[str, Any]] = field(default_factory=list)  # (block, defining expression)
    sampled: list[Sampled] = field(default_factory=list)
    # cost terms of one function at samples of plain variables and constants (SampledSum), by
    # their index in costs, with their inputs: planner/derivatives.py finds their constant Hessians
    sampled_costs: dict[int, tuple[Sampled, Any]] = field(default_factory=dict)
    n_x: int = 0
    n_g: int = 0

    def variable(self, name: str, shape: tuple[int, ...], x0: Any = 0.0, lb: Any = -np.inf,
                 ub: Any = np.inf) -> Any:
        """A block of decision variables, returned as an SX of `shape` (vector or matrix rows)."""
        n = int(np.prod(shape))
        sym = ca.SX.sym(name, n)
        self.blocks[name] = Block(name, self.n_x, shape)
        self.n_x += n
        self.x.append(sym)
        for lst, v in ((self.x0, x0), (self.lbx, lb), (self.ubx, ub)):
            lst.append(np.broadcast_to(np.asarray(v, float), shape).reshape(-1).copy())
        if len(shape) == 1:
            return sym
        # row-major matrix view: row r is sym[r*cols:(r+1)*cols]
        return ca.reshape(sym, shape[1], shape[0]).T

    def constrain(self, family: str, expr: Any, lb: Any, ub: Any, times: Any = None) -> None:
        """Rows lb <= expr <= ub. times: the time each row samples (numbers, or expressions of the
        switch times for phase-local samples), which a replan reads to drop the rows of the past
        (planner/replan.py); None for rows that sample no time."""
        expr = ca.vec(ca.SX(expr)) if not isinstance(expr, ca.SX) else ca.vec(expr)
        n = expr.numel()
        if n == 0:
            return
        if times is None:
            times = np.full(n, np.nan)
        if isinstance(times, list):
            times = ca.vertcat(*[ca.SX(v) for v in times])
        times = ca.vec(times) if isinstance(times, ca.SX) else ca.SX(ca.DM(np.asarray(times, float).reshape(-1)))
        if times.numel() != n:
            raise ValueError(f"{family}: {times.numel()} row times for {n} rows")
        self.g_times.append(times)
        self.g.append(expr)
        self.lbg.append(np.broadcast_to(np.asarray(lb, float).reshape(-1) if np.ndim(lb) else lb, (n,)).astype(float))
        self.ubg.append(np.broadcast_to(np.asarray(ub, float).reshape(-1) if np.ndim(ub) else ub, (n,)).astype(float))
        self.g_names.append((family, self.n_g, n))
        self.n_g += n

    def constrain_sampled(self, family: str, fn: Any, inputs: Any, lb: Any, ub: Any, times: Any = None) -> None:
        """Rows lb <= fn(inputs[:, k]) <= ub for every column k of inputs (n_in, K), sample-major.

        When every input is a decision variable or a constant, the family is differentiated per
        function (planner/derivatives.py): its Hessian is built once, not once per sample. Otherwise
        (e.g. splines not lifted) its rows are an ordinary expression family."""
        inputs = ca.SX(inputs)
        expr = ca.vec(fn.map(inputs.size2())(inputs))
        first = self.n_g
        self.constrain(family, expr, lb, ub, times)
        s = self._sampled(family, first, fn, inputs)
        if s is not None:
            self.sampled.append(s)

    def _sampled(self, family: str, first: int, fn: Any, inputs: Any) -> Sampled | None:
        """fn at inputs' columns as a Sampled (each input a plain variable or a constant), or None."""
        flat = ca.densify(ca.vec(inputs))  # column k holds sample k
        x = self.xvec()
        rows_j, cols_j = (np.asarray(v, int) for v in ca.jacobian(flat, x).sparsity().get_triplet())
        # plain: an input that reads one variable is that variable (their difference folds to 0), and
        # one that reads none is a number; checked on whole vectors, not per element (0.2 s on case1-x)
        if len(np.unique(rows_j)) != len(rows_j):
            return None
        numbers = np.setdiff1d(np.arange(flat.numel()), rows_j)
        if (len(rows_j) and not (flat[rows_j.tolist()] - x[cols_j.tolist()]).is_zero()) \
                or (len(numbers) and not flat[numbers.tolist()].is_constant()):
            return None
        cols = np.full(flat.numel(), -1)
        cols[rows_j] = cols_j
        const = np.array(ca.Function("c", [x], [flat])(np.zeros(self.n_x))).ravel()
        K, n_in = inputs.size2(), inputs.size1()
        return Sampled(family, first, fn, cols.reshape(K, n_in), np.where(cols < 0, const, 0.0).reshape(K, n_in))

    def lifted_variable(self, name: str, expr: Any, x0: np.ndarray, times: np.ndarray) -> Any:
        """A (K, 3) block equal to expr (K*3 rows, family "lifted_samples"): a value sampled once
        and shared by every family that reads it, instead of its whole expression in each.
        times (K,): when each sample is taken."""
        V = self.variable(name, x0.shape, x0)
        self.constrain("lifted_samples", ca.vec(V.T) - ca.vec(expr.T), 0.0, 0.0,  # row-major, as V
                       times=np.repeat(np.asarray(times, float), x0.shape[1]))
        self.lifted.append((name, expr))
        return V

    def lifted_function(self) -> Any:
        """x -> the values of every lifted block, concatenated in block order (they are the last
        blocks of x: formulation.build lifts after every other variable)."""
        vals = [ca.vec(ca.SX(expr).T) for _, expr in self.lifted]
        return ca.Function("lift", [self.xvec()], [ca.vertcat(*vals) if vals else ca.SX(0, 1)])

    def complete(self, x: np.ndarray) -> np.ndarray:
        """x with every lifted block recomputed from the other variables (a consistent point)."""
        x = np.array(x, float).copy()
        if self.lifted:
            first = self.blocks[self.lifted[0][0]].offset
            x[first:] = np.array(self.lifted_function()(x)).ravel()
        return x

    def row_time_function(self) -> Any:
        """x -> the time each constraint row samples (NaN: none); phase-local samples move with
        the switch times, so their time depends on x."""
        t = ca.vertcat(*self.g_times) if self.g_times else ca.SX(0, 1)
        return ca.Function("row_times", [self.xvec()], [t])

    def cost(self, name: str, weight: float, expr: Any) -> None:
        """A weighted cost term: an SX scalar, or a SampledSum."""
        if not weight:
            return
        if isinstance(expr, SampledSum):
            s = self._sampled(name, -1, expr.fn, expr.inputs) if expr.inputs.size2() else None
            if s is not None:
                self.sampled_costs[len(self.costs)] = (s, expr.inputs)
            expr = expr.expr()
        self.costs.append((name, float(weight), expr))

    # -- assembled views ------------------------------------------------------------------------
    def xvec(self) -> Any:
        return ca.vertcat(*self.x)

    def gvec(self) -> Any:
        return ca.vertcat(*self.g) if self.g else ca.SX(0, 1)

    def objective(self) -> Any:
        return sum((w * e for _, w, e in self.costs), ca.SX(0))

    def arrays(self) -> dict[str, np.ndarray]:
        cat = lambda a: np.concatenate(a) if a else np.zeros(0)  # noqa: E731
        return dict(x0=cat(self.x0), lbx=cat(self.lbx), ubx=cat(self.ubx), lbg=cat(self.lbg), ubg=cat(self.ubg))

    def row_family(self, row: int) -> tuple[str, int]:
        for fam, first, n in self.g_names:
            if first <= row < first + n:
                return fam, row - first
        return "?", row

    def block_values(self, x: np.ndarray, name: str) -> np.ndarray:
        b = self.blocks[name]
        n = int(np.prod(b.shape))
        return np.asarray(x[b.offset:b.offset + n]).reshape(b.shape)
