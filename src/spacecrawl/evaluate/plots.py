"""Tracking figures in the style of the paper's Figs. 9, 10 and 14: planned (dashed) vs achieved
(solid) body position and orientation, and EE position per arm with the planned swings shaded;
and the held-out learning curves of `spacecrawl validate`."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display on servers or in CI
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

AXES = ("x", "y", "z")
COLORS = ("tab:red", "tab:green", "tab:blue")


def plot_base(series: dict[str, np.ndarray], title: str, path: Path) -> Path:
    t = series["t"]
    fig, (ax_p, ax_o) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for k, (a, c) in enumerate(zip(AXES, COLORS)):
        ax_p.plot(t, series["planned_base_pos"][:, k], "--", color=c, lw=1.2, label=f"{a} planned")
        ax_p.plot(t, series["achieved_base_pos"][:, k], "-", color=c, lw=1.0, label=f"{a} achieved")
    for k, (a, c) in enumerate(zip(("roll", "pitch", "yaw"), COLORS)):
        ax_o.plot(t, series["planned_base_euler"][:, k], "--", color=c, lw=1.2, label=f"{a} planned")
        ax_o.plot(t, series["achieved_base_euler"][:, k], "-", color=c, lw=1.0, label=f"{a} achieved")
    ax_p.set_ylabel("body position (m)")
    ax_o.set_ylabel("body orientation (rad)")
    ax_o.set_xlabel("time (s)")
    for ax in (ax_p, ax_o):
        ax.grid(alpha=0.3)
        ax.legend(ncol=3, fontsize=7, loc="best")
    ax_p.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_ee(series: dict[str, np.ndarray], arm_names: tuple[str, ...], title: str, path: Path) -> Path:
    t = series["t"]
    n = len(arm_names)
    cols = 2 if n > 1 else 1
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 3.2 * rows), sharex=True, squeeze=False)
    for i, arm in enumerate(arm_names):
        ax = axes[i // cols][i % cols]
        swing = ~series["planned_contact"][:, i]
        ax.fill_between(t, 0, 1, where=swing, transform=ax.get_xaxis_transform(), color="0.85", lw=0,
                        label="planned swing")
        for k, (a, c) in enumerate(zip(AXES, COLORS)):
            ax.plot(t, series["planned_ee_pos"][:, i, k], "--", color=c, lw=1.2, label=f"{a} planned")
            ax.plot(t, series["achieved_ee_pos"][:, i, k], "-", color=c, lw=1.0, label=f"{a} achieved")
        ax.set_title(f"{arm} end-effector", fontsize=9)
        ax.set_ylabel("position (m)")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(ncol=4, fontsize=6, loc="best")
    for j in range(n, rows * cols):
        axes[j // cols][j % cols].axis("off")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def run_label(policy: str) -> str:
    """The training run a validated export belongs to: RUN/export_itN and RUN/export -> RUN's name."""
    p = Path(policy)
    return p.parent.name if p.name.startswith("export") else p.name


def plot_validation(rows: list[dict], path: Path, goal: float = 0.9) -> Path:
    """Held-out learning curves: each run's rl / rl-base mean error ratio (`spacecrawl validate`
    lines) against its training samples, with the base (1) and the goal ratio marked."""
    runs: dict[str, list[tuple[float, float]]] = {}
    for r in rows:
        if r.get("samples") is not None and r.get("rl_over_base_all") is not None:
            runs.setdefault(run_label(r["policy"]), []).append((r["samples"] / 1e6, r["rl_over_base_all"]))
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, pts in sorted(runs.items()):
        x, y = zip(*sorted(pts))
        ax.plot(x, y, "o-", ms=4, label=label)
    ax.axhline(1.0, color="0.4", lw=0.8, ls="--", label="rl-base")
    ax.axhline(goal, color="tab:green", lw=0.8, ls=":", label=f"goal {goal:g}")
    ax.set_xlabel("training samples (M)")
    ax.set_ylabel("held-out error, rl / rl-base")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
