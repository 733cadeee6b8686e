"""The three variants of the geometry (NumPy, torch, CasADi) agree, the log map near pi included;
the one surface-normal function gives the same normals for NumPy and torch inputs."""

from __future__ import annotations

import numpy as np
import pytest

from spacecrawl import geometry as G

torch = pytest.importorskip("torch")
from spacecrawl.geometry import tensors as GT  # noqa: E402


def _random_rotations(rng, n):
    q = rng.normal(size=(n, 4))
    return G.quat_to_matrix(q / np.linalg.norm(q, axis=-1, keepdims=True))


def test_euler_and_quat_matrices_agree_across_variants():
    casadi = pytest.importorskip("casadi")
    from spacecrawl.geometry.symbolic import euler_to_matrix as euler_ca

    rng = np.random.default_rng(0)
    e = rng.uniform(-3, 3, (32, 3))
    R = G.euler_to_matrix(e)
    assert np.allclose(GT.euler_to_matrix(torch.as_tensor(e)).numpy(), R, atol=1e-14)
    for k in range(4):
        assert np.allclose(np.array(casadi.DM(euler_ca(casadi.DM(e[k])))), R[k], atol=1e-14)
    assert np.allclose(G.euler_to_matrix(G.matrix_to_euler(R)), R, atol=1e-12)
    q = rng.normal(size=(32, 4))
    assert np.allclose(GT.quat_to_matrix(torch.as_tensor(q)).numpy(), G.quat_to_matrix(q), atol=1e-14)
    assert np.allclose(G.quat_to_matrix(G.matrix_to_quat(R)), R, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-10, 1e-4, 1.0, 3.0, np.pi - 1e-7, np.pi])
def test_log_and_exp_maps_agree_and_invert(angle):
    rng = np.random.default_rng(1)
    axis = rng.normal(size=(16, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    v = axis * angle
    R = np.stack([G.rotation_from_vector(x) for x in v])
    Rt = GT.rotation_from_vector(torch.as_tensor(v))
    assert np.allclose(Rt.numpy(), R, atol=1e-12)
    w_np, w_t = G.rotation_vector(R), GT.rotation_vector(torch.as_tensor(R)).numpy()
    # near pi the axis sign is free (v and -v are the same rotation): compare the rotations they give
    for w in (w_np, w_t):
        assert np.allclose(np.linalg.norm(w, axis=-1), angle, atol=1e-6)
        assert np.allclose(np.stack([G.rotation_from_vector(x) for x in w]), R, atol=1e-6)
    if angle < 3.0:
        assert np.allclose(w_np, v, atol=1e-9) and np.allclose(w_t, v, atol=1e-9)


def test_align_agrees_and_handles_opposite_vectors():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(8, 3))
    b = rng.normal(size=(8, 3))
    a /= np.linalg.norm(a, axis=-1, keepdims=True)
    b /= np.linalg.norm(b, axis=-1, keepdims=True)
    b[0] = -a[0]
    Rt = GT.align(torch.as_tensor(a), torch.as_tensor(b)).numpy()
    for k in range(8):
        R = G.align(a[k], b[k])
        assert np.allclose(R @ a[k], b[k], atol=1e-9) and np.allclose(Rt[k] @ a[k], b[k], atol=1e-9)


def test_quat_multiply_composes_rotations():
    rng = np.random.default_rng(3)
    qa, qb = rng.normal(size=(8, 4)), rng.normal(size=(8, 4))
    qa /= np.linalg.norm(qa, axis=-1, keepdims=True)
    qb /= np.linalg.norm(qb, axis=-1, keepdims=True)
    qab = GT.quat_multiply(torch.as_tensor(qa), torch.as_tensor(qb)).numpy()
    assert np.allclose(G.quat_to_matrix(qab), G.quat_to_matrix(qa) @ G.quat_to_matrix(qb), atol=1e-12)


def test_surface_normals_numpy_and_torch_agree():
    from spacecrawl.surface import CylinderSurface, FlatSurface

    x, y = np.linspace(-0.5, 0.5, 7), np.linspace(-0.3, 0.3, 7)
    for s in (FlatSurface(), CylinderSurface(radius=2.0)):
        n = s.normals(x, y)
        nt = s.normals(torch.as_tensor(x), torch.as_tensor(y))
        assert n.shape == (7, 3) and np.allclose(np.linalg.norm(n, axis=-1), 1.0)
        assert torch.is_tensor(nt) and np.allclose(nt.numpy(), n, atol=1e-14)
        gx, gy = s.gradient(x, y)  # the normal is orthogonal to the surface's tangents
        assert np.allclose((n * np.stack([np.ones_like(x), np.zeros_like(x), gx], -1)).sum(-1), 0, atol=1e-12)
        assert np.allclose((n * np.stack([np.zeros_like(x), np.ones_like(x), gy], -1)).sum(-1), 0, atol=1e-12)
