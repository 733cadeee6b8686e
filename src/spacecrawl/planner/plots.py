"""Figures of a plan (PNG, matplotlib Agg): body pose, thrust, body acceleration, EE positions,
EE forces, gait diagram; overlays of several plans (thrusters on/off, the studies)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from spacecrawl.plan.file import Plan  # noqa: E402

AX = ("x", "y", "z")


# Fixed margins in inches instead of tight_layout, which measured 2.4 of the 6 figures' 5.6 s
# (half the wall time of writing them) in a `spacecrawl plan`.
MARGIN_IN = {"left": 0.85, "right": 0.2, "bottom": 0.55, "top": 0.35}


def _save(fig, path: Path) -> Path:
    w, h = fig.get_size_inches()
    m = MARGIN_IN
    fig.subplots_adjust(left=m["left"] / w, right=1 - m["right"] / w, bottom=m["bottom"] / h, top=1 - m["top"] / h,
                        wspace=0.4, hspace=0.45)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plan_figures(plans: dict[str, Plan], out_dir: str | Path) -> list[Path]:
    """All figures, drawn here; with several plans (label -> plan) each panel overlays them."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    return [_save(make(), d / name) for name, make in _figures(plans)]


def _figures(plans: dict[str, Plan]) -> list:
    """(file name, function that draws the figure) for every figure of a plan."""
    first = next(iter(plans.values()))
    styles = ["-", "--", ":", "-."]

    def body_pose():
        fig, axs = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
        for (lab, p), ls in zip(plans.items(), styles):
            for k in range(3):
                axs[0, k].plot(p.t, p.base_pos[:, k], ls, label=lab)
                axs[1, k].plot(p.t, np.degrees(p.base_euler[:, k]), ls, label=lab)
        for k in range(3):
            axs[0, k].set_ylabel(f"body {AX[k]} [m]")
            axs[1, k].set_ylabel(f"{('roll', 'pitch', 'yaw')[k]} [deg]")
            axs[1, k].set_xlabel("t [s]")
        axs[0, 0].legend()
        return fig

    def thrust():
        fig, axs = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
        for (lab, p), ls in zip(plans.items(), styles):
            for k in range(3):
                axs[0].plot(p.t, p.thrust_body[:, k], ls, label=f"{lab} u_{AX[k]}")
            for k in range(6):
                axs[1].plot(p.t, p.thrusters[:, k], ls, label=f"{lab} {('+x', '-x', '+y', '-y', '+z', '-z')[k]}")
        axs[0].set_ylabel("net body thrust [N]")
        axs[1].set_ylabel("thrusters [N]")
        axs[1].set_xlabel("t [s]")
        axs[0].legend(fontsize=7, ncol=3)
        axs[1].legend(fontsize=7, ncol=6)
        return fig

    def body_acceleration():
        fig, ax = plt.subplots(figsize=(10, 4))
        for (lab, p), ls in zip(plans.items(), styles):
            for k in range(3):
                ax.plot(p.t, p.base_acc[:, k], ls, label=f"{lab} a_{AX[k]}")
        ax.set_ylabel("body acceleration [m/s^2]")
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7, ncol=3)
        return fig

    Z = len(first.arm_names)

    def ee(key: str, unit: str):
        fig, axs = plt.subplots(Z, 3, figsize=(12, 2.2 * Z), sharex=True, squeeze=False)
        for (lab, p), ls in zip(plans.items(), styles):
            arr = getattr(p, key)
            for i in range(Z):
                for k in range(3):
                    axs[i, k].plot(p.t, arr[:, i, k], ls, label=lab)
        for i in range(Z):
            for k in range(3):
                axs[i, k].set_ylabel(f"{first.arm_names[i]} {AX[k]} [{unit}]", fontsize=8)
        for k in range(3):
            axs[-1, k].set_xlabel("t [s]")
        axs[0, 0].legend(fontsize=7)
        return fig

    def gait():
        fig, axs = plt.subplots(len(plans), 1, figsize=(10, 1.0 + 0.5 * Z * len(plans)), squeeze=False)
        for ax, (lab, p) in zip(axs[:, 0], plans.items()):
            for i in range(Z):
                c = p.contact[:, i]
                ax.fill_between(p.t, i + 0.1, i + 0.9, where=c, step="mid", color="tab:blue")
            ax.set_yticks(np.arange(Z) + 0.5, p.arm_names)
            ax.set_title(f"gait ({lab}): blue = docked", fontsize=9)
            ax.set_xlim(p.t[0], p.t[-1])
        axs[-1, 0].set_xlabel("t [s]")
        return fig

    return [("body_pose.png", body_pose), ("thrust.png", thrust), ("body_acceleration.png", body_acceleration),
            ("ee_positions.png", lambda: ee("ee_pos", "m")), ("ee_forces.png", lambda: ee("ee_force", "N")),
            ("gait.png", gait)]


def study_figure(plans: dict[str, Plan], out_path: str | Path, arm: int = 0, title: str = "") -> Path:
    """EE position and interaction force of one arm for several plans (paper Figs. 8-9)."""
    fig, axs = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for lab, p in plans.items():
        for k in range(3):
            axs[0, k].plot(p.t, p.ee_pos[:, arm, k], label=lab)
            axs[1, k].plot(p.t, p.ee_force[:, arm, k], label=lab)
    name = next(iter(plans.values())).arm_names[arm]
    for k in range(3):
        axs[0, k].set_ylabel(f"{name} EE {AX[k]} [m]")
        axs[1, k].set_ylabel(f"{name} force {AX[k]} [N]")
        axs[1, k].set_xlabel("t [s]")
    axs[0, 0].legend()
    fig.suptitle(title)
    return _save(fig, Path(out_path))
