"""One surface, three views: NumPy heights, CasADi symbols and MuJoCo geometry agree."""

import casadi as ca
import mujoco
import numpy as np
import pytest

from spacecrawl.robot.model_builder import build_model
from spacecrawl.surface import CylinderSurface, FlatSurface, HeightMapSurface, StepSurface, parse_surface
from spacecrawl.config import Section
from spacecrawl.errors import ConfigError


def bumpy_map():
    xs, ys = np.linspace(-2, 2, 41), np.linspace(-1.5, 1.5, 31)
    X, Y = np.meshgrid(xs, ys)
    return HeightMapSurface(xs, ys, 0.05 * np.sin(X) * np.cos(2 * Y))


SURFACES = [FlatSurface(z=0.1), StepSurface(height_m=0.06, x0=0.5, width=0.2), CylinderSurface(radius=2.5),
            bumpy_map()]


@pytest.mark.parametrize("s", SURFACES, ids=lambda s: type(s).__name__)
def test_numpy_and_casadi_views_agree(s):
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    f = ca.Function("m", [x, y], [s.height_casadi(x, y)])
    pts = np.random.default_rng(0).uniform(-1.0, 1.0, (20, 2))
    for px, py in pts:
        assert float(f(px, py)) == pytest.approx(float(s.height(px, py)), abs=1e-9)


@pytest.mark.parametrize("s", SURFACES, ids=lambda s: type(s).__name__)
def test_gradient_matches_finite_differences(s):
    h = 1e-5
    for px, py in [(0.3, -0.2), (0.55, 0.4), (-0.7, 0.9)]:
        gx, gy = s.gradient(px, py)
        fx = (s.height(px + h, py) - s.height(px - h, py)) / (2 * h)
        fy = (s.height(px, py + h) - s.height(px, py - h)) / (2 * h)
        assert float(gx) == pytest.approx(float(fx), abs=1e-5)
        assert float(gy) == pytest.approx(float(fy), abs=1e-5)


@pytest.mark.parametrize("s", SURFACES, ids=lambda s: type(s).__name__)
def test_mujoco_geometry_is_the_same_shape(s, robot):
    model = build_model(robot, s)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    gid = model.geom("surface").id
    geomid = np.zeros(1, np.int32)
    for px, py in [(0.3, -0.2), (0.55, 0.4), (-0.7, 0.9), (1.2, 0.1)]:
        # cast a ray straight down onto the surface geom only
        top = 3.0
        d = mujoco.mj_ray(model, data, np.array([px, py, top]), np.array([0, 0, -1.0]),
                         np.array([1, 0, 0, 0, 0, 0], np.uint8), 1, -1, geomid)
        assert geomid[0] == gid
        # the hfield is piecewise linear on a 2 cm grid: allow the interpolation error of curved shapes
        assert top - d == pytest.approx(float(s.height(px, py)), abs=2e-3)


def test_height_map_rejects_bad_grids():
    with pytest.raises(ConfigError, match="heights must be"):
        HeightMapSurface(np.linspace(0, 1, 5), np.linspace(0, 1, 4), np.zeros((5, 5)))
    with pytest.raises(ConfigError, match="NaN"):
        HeightMapSurface(np.linspace(0, 1, 3), np.linspace(0, 1, 3), np.full((3, 3), np.nan))


def test_surface_config_is_strict(tmp_path):
    with pytest.raises(ConfigError, match="surface.type"):
        parse_surface(Section({"type": "sphere"}, "surface", "s.toml"))
    with pytest.raises(ConfigError, match="surface.hieght"):
        parse_surface(Section({"type": "step", "hieght": 0.1}, "surface", "s.toml"))
    with pytest.raises(ConfigError, match="missing file"):
        parse_surface(Section({"type": "heightmap", "file": "nope.npz"}, "surface", "s.toml"), tmp_path)
    m = bumpy_map()
    np.savez(tmp_path / "map.npz", xs=m.xs, ys=m.ys, heights=m.heights)
    s = parse_surface(Section({"type": "heightmap", "file": "map.npz"}, "surface", "s.toml"), tmp_path)
    assert float(s.height(0.5, 0.2)) == pytest.approx(float(m.height(0.5, 0.2)))
