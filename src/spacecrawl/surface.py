"""Target surface m(x, y): one shape with three views — NumPy (heights, gradients),
CasADi (symbolic, for the planner) and MuJoCo (collision geometry for the simulator).

Shapes: flat plate (default), a smooth step, a cylindrical hull, and a height-map grid.
Heights are in the target frame O (z up, away from the spacecraft).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spacecrawl.config import Section
from spacecrawl.errors import ConfigError

# Extent of the simulated surface patch (half sizes, m) when the shape does not set one.
DEFAULT_EXTENT = (4.0, 4.0)


class Surface(ABC):
    """m(x, y) and its views. Subclasses write the math once in `_expr`, generic over NumPy and CasADi."""

    extent: tuple[float, float] = DEFAULT_EXTENT
    center: tuple[float, float] = (0.0, 0.0)

    @abstractmethod
    def _expr(self, x: Any, y: Any, lib: Any) -> Any:
        """Height as an expression in x, y using the math library `lib` (numpy or casadi)."""

    def height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        return np.asarray(self._expr(np.asarray(x, float), np.asarray(y, float), np))

    def height_torch(self, x: Any, y: Any) -> Any:
        """Height of torch tensors x, y on their device (the simulator's dock capture on the warp
        backend); a shape whose expression is not torch-generic (a height map) is evaluated on the host."""
        import torch

        if self.torch_expr:
            return self._expr(x, y, torch) + torch.zeros_like(x)
        h = self.height(x.detach().cpu().numpy(), y.detach().cpu().numpy())
        return torch.as_tensor(h, dtype=x.dtype, device=x.device)

    torch_expr = True  # `_expr` runs on torch tensors (torch has the math functions it uses)

    def height_casadi(self, x: Any, y: Any) -> Any:
        """Symbolic height for the planner (CasADi SX/MX/DM)."""
        import casadi as ca  # here, not at the top: simulation and training run without CasADi

        return self._expr(x, y, ca)

    def gradient(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(dm/dx, dm/dy) from the exact CasADi derivative of the same expression."""
        f = self._grad_fn()
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        g = np.array(f(x.ravel()[None, :], y.ravel()[None, :]))
        return g[0].reshape(x.shape), g[1].reshape(x.shape)

    def normals(self, x: Any, y: Any) -> Any:
        """(..., 3) unit normals at (x, y): the one surface-normal function. NumPy arrays or
        torch tensors (returned on their device and dtype); flat surfaces skip the CasADi call."""
        if hasattr(x, "detach"):  # a torch tensor (torch is imported only by those who pass one)
            import torch

            if self.is_flat():
                return torch.tensor([0.0, 0.0, 1.0], dtype=x.dtype, device=x.device).expand(x.shape + (3,)).clone()
            n = self.normals(x.detach().cpu().numpy(), y.detach().cpu().numpy())
            return torch.as_tensor(n, dtype=x.dtype, device=x.device)
        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        if self.is_flat():
            return np.broadcast_to(np.array([0.0, 0.0, 1.0]), x.shape + (3,)).copy()
        gx, gy = self.gradient(x, y)
        n = np.stack([-gx, -gy, np.ones_like(gx)], -1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def _grad_fn(self) -> Any:
        if not hasattr(self, "_grad_cache"):
            import casadi as ca

            xs, ys = ca.SX.sym("x"), ca.SX.sym("y")
            h = self.height_casadi(xs, ys)
            f = ca.Function("grad", [xs, ys], [ca.vertcat(ca.jacobian(h, xs), ca.jacobian(h, ys))])
            self._grad_cache = f
        return self._grad_cache

    def is_flat(self) -> bool:
        return False

    def contains(self, x: np.ndarray | float, y: np.ndarray | float, margin: float = 0.0) -> np.ndarray:
        """Whether (x, y) lies over the surface patch (its extent about its center), `margin` inside
        the edges: a plate has edges, and nothing docks beyond them."""
        (rx, ry), (cx, cy) = self.extent, self.center
        if not hasattr(x, "abs"):  # floats, lists and arrays as NumPy arrays; torch tensors stay tensors
            x, y = np.asarray(x, float), np.asarray(y, float)
        return (abs(x - cx) <= rx - margin) & (abs(y - cy) <= ry - margin)

    def add_to_spec(self, spec: Any, resolution: float = 0.02) -> None:
        """Add the surface to a MuJoCo model spec as collision geometry named 'surface'.

        A flat plate becomes a box; any other shape becomes a height field sampled from the
        same expression the planner uses, so planner and simulator see one surface.
        """
        import mujoco

        rx, ry = self.extent
        cx, cy = self.center
        if self.is_flat():
            z0 = float(self.height(cx, cy))
            spec.worldbody.add_geom(name="surface", type=mujoco.mjtGeom.mjGEOM_BOX, size=[rx, ry, 0.05],
                                    pos=[cx, cy, z0 - 0.05], rgba=[0.55, 0.57, 0.6, 1.0])
            return
        ncol, nrow = int(2 * rx / resolution) + 1, int(2 * ry / resolution) + 1
        xs, ys = np.linspace(cx - rx, cx + rx, ncol), np.linspace(cy - ry, cy + ry, nrow)
        X, Y = np.meshgrid(xs, ys)  # rows run along y, as MuJoCo's hfield
        H = self.height(X, Y)
        lo, hi = float(H.min()), float(H.max())
        span = max(hi - lo, 1e-3)
        spec.add_hfield(name="surface_hfield", size=[rx, ry, span, 0.1], nrow=nrow, ncol=ncol,
                        userdata=((H - lo) / span).ravel().tolist())
        spec.worldbody.add_geom(name="surface", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="surface_hfield",
                                pos=[cx, cy, lo], rgba=[0.55, 0.57, 0.6, 1.0])


@dataclass
class FlatSurface(Surface):
    z: float = 0.0
    extent: tuple[float, float] = DEFAULT_EXTENT

    def _expr(self, x, y, lib):
        return 0.0 * x + 0.0 * y + self.z

    def is_flat(self) -> bool:
        return True


@dataclass
class StepSurface(Surface):
    """A smooth step of `height` at x = x0, rising over `width` (tanh profile): a raised panel edge."""

    height_m: float = 0.05
    x0: float = 0.6
    width: float = 0.1
    extent: tuple[float, float] = DEFAULT_EXTENT

    def _expr(self, x, y, lib):
        return 0.5 * self.height_m * (1.0 + lib.tanh((x - self.x0) / (0.5 * self.width))) + 0.0 * y


@dataclass
class CylinderSurface(Surface):
    """A cylindrical hull of radius R whose axis runs along x, top at z = 0: m = sqrt(R^2 - y^2) - R."""

    radius: float = 3.0
    extent: tuple[float, float] = (4.0, 1.5)

    def _expr(self, x, y, lib):
        return lib.sqrt(self.radius ** 2 - y * y) - self.radius + 0.0 * x


@dataclass
class HeightMapSurface(Surface):
    """A height-map grid (e.g. from a point cloud), interpolated by a cubic B-spline (C2, so IPOPT's
    exact Hessians exist). heights[i, j] is the height at (xs[j], ys[i])."""

    xs: np.ndarray = field(default_factory=lambda: np.linspace(-4, 4, 81))
    ys: np.ndarray = field(default_factory=lambda: np.linspace(-4, 4, 81))
    heights: np.ndarray = field(default_factory=lambda: np.zeros((81, 81)))

    def __post_init__(self):
        self.xs, self.ys, self.heights = (np.asarray(a, float) for a in (self.xs, self.ys, self.heights))
        if self.heights.shape != (len(self.ys), len(self.xs)):
            raise ConfigError(f"height map: heights must be {len(self.ys)} x {len(self.xs)} "
                              f"(rows along y), got {self.heights.shape}")
        if not np.all(np.isfinite(self.heights)):
            raise ConfigError("height map: heights contain NaN or infinity")
        import casadi as ca

        # casadi wants the grid column-major in (x, y)
        self._interp = ca.interpolant("m", "bspline", [self.xs, self.ys], self.heights.T.ravel(order="F"))
        self.extent = (0.5 * (self.xs[-1] - self.xs[0]), 0.5 * (self.ys[-1] - self.ys[0]))
        self.center = (0.5 * (self.xs[-1] + self.xs[0]), 0.5 * (self.ys[-1] + self.ys[0]))

    torch_expr = False  # the B-spline is CasADi's: evaluated on the host

    def _expr(self, x, y, lib):
        if lib is np:
            x, y = np.broadcast_arrays(x, y)
            pts = np.vstack([x.ravel(), y.ravel()])
            return np.array(self._interp(pts)).reshape(x.shape)
        import casadi as ca

        return self._interp(ca.vertcat(x, y))


def parse_surface(sec: Section, base_dir: Path | None = None) -> Surface:
    """Build a surface from a config table: type = flat | step | cylinder | heightmap."""
    kind = sec.string("type", "flat", choices=("flat", "step", "cylinder", "heightmap"))
    if kind == "flat":
        s: Surface = FlatSurface(z=sec.number("z", 0.0))
    elif kind == "step":
        s = StepSurface(height_m=sec.number("height", 0.05), x0=sec.number("x0", 0.6),
                        width=sec.number("width", 0.1, positive=True))
    elif kind == "cylinder":
        r = sec.number("radius", 3.0, positive=True)
        s = CylinderSurface(radius=r, extent=(4.0, min(1.5, 0.9 * r)))
    else:
        f = sec.string("file")
        p = Path(f) if base_dir is None or Path(f).is_absolute() else base_dir / f
        if not p.is_file():
            sec.fail(f"{sec.where}.file", f"names a missing file: {p}")
        try:
            d = np.load(p)
            s = HeightMapSurface(d["xs"], d["ys"], d["heights"])
        except (KeyError, ValueError, OSError) as e:
            sec.fail(f"{sec.where}.file", f"is not a height map .npz with xs, ys, heights ({e})")
    if kind != "heightmap":  # a height map's extent is its grid
        s.extent = tuple(sec.vector("extent", 2, s.extent, positive=True))  # half sizes (m) of the patch
        s.center = tuple(sec.vector("center", 2, s.center))
    sec.done()
    return s
