"""learn/gradient_snr.py: the cosine arithmetic, and a run on a real (tiny) checkpoint."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")

from spacecrawl.errors import SpacecrawlError  # noqa: E402
from spacecrawl.learn.gradient_snr import gradient_snr, main, pairwise_cosines  # noqa: E402
from spacecrawl.learn.train import train  # noqa: E402
from test_learn_train import synthetic_plans, tiny  # noqa: E402


def test_pairwise_cosines():
    g = np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0], [-1.0, 0.0, 0.0]])
    np.testing.assert_allclose(pairwise_cosines(g), [1.0, 0.0, -1.0, 0.0, -1.0, 0.0], atol=1e-12)
    rng = np.random.default_rng(0)
    noise = rng.normal(size=(4, 20000))
    assert np.abs(pairwise_cosines(noise)).max() < 0.05  # independent noise: nearly orthogonal
    assert min(pairwise_cosines(noise + 5.0 * np.ones(20000))) > 0.9  # a shared signal dominates


def test_gradient_snr_on_a_checkpoint(tmp_path):
    cfg, plans = tiny(1), synthetic_plans()
    train(cfg, tmp_path / "run", log=lambda s: None, plans=plans)
    ckpt = tmp_path / "run" / "checkpoints" / "latest.pt"
    out = gradient_snr(cfg, ckpt, 3, tmp_path / "run", plans=plans)
    assert out["rollouts"] == 3 and out["samples_each"] == 4 * 8 and len(out["cosines"]) == 3
    assert out["parameters"] > 1000 and all(-1.0 <= c <= 1.0 for c in out["cosines"])
    assert 0.0 < out["mean_grad_norm_ratio"] <= 1.0
    with pytest.raises(SpacecrawlError, match="at least 2"):
        gradient_snr(cfg, ckpt, 1, tmp_path / "run", plans=plans)
    assert main(["--checkpoint", str(tmp_path / "missing.pt")]) == 1
