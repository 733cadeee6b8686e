"""What the viewer shows, read from a folder: a plan (`spacecrawl plan`), a tracking run
(`spacecrawl track`) or a faults run (`spacecrawl faults`, one run per fault).

A `Recording` is one motion sampled at the viewer's frame rate: the robot's joint state (a run's
achieved motion, or a plan posed by inverse kinematics), the plan beside it (its posed robot, body
path, footholds and EE targets), the pad forces and the thrust as world vectors, the dock events,
and the curves of the side panel. A run is drawn from its own recorded series; the robot model
and surface come from the plan the run tracked (`plan_dir` in tracking.json).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from spacecrawl.errors import SpacecrawlError
from spacecrawl.evaluate.metrics import distance_series
from spacecrawl.geometry import euler_to_matrix, quat_to_matrix
from spacecrawl.plan.track import TrackPlan, load_track_plan
from spacecrawl.view.meshes import body_poses

VIEW_HZ = 25.0  # frames per simulated second: smooth playback, a few hundred frames for a 20 s run


@dataclass(frozen=True)
class DockEvent:
    t: float
    arm: str
    what: str  # "docked", "released" or "broke away"
    pos: np.ndarray  # (3,) the pad's position then


@dataclass
class Recording:
    name: str
    kind: str  # "plan" or "run"
    plan: TrackPlan  # the plan file's robot and surface (for a run, the plan it tracked)
    t: np.ndarray  # (F,) s
    qpos: np.ndarray  # (F, nq) the robot drawn solid
    ghost_qpos: np.ndarray | None  # (F, nq) the plan posed beside a run (None for a plan)
    ee_pos: np.ndarray  # (F, zeta, 3) the drawn robot's pads, where the force arrows start
    ee_target: np.ndarray  # (F, zeta, 3) the planned pad positions
    docked: np.ndarray  # (F, zeta) bool: docked (a run) or in contact (a plan)
    force: np.ndarray  # (F, zeta, 3) N, on the robot through each pad, target frame
    thrust: np.ndarray  # (F, 3) N, on the body, target frame
    body_pos: np.ndarray  # (F, 3) the drawn robot's body
    body_path: np.ndarray  # (K, 3) the planned body path
    footholds: np.ndarray  # (M, 3) the planned stance positions
    foothold_arm: np.ndarray  # (M,) arm index of each
    model: object = None  # the MuJoCo model of the plan's robot and surface
    poses: tuple[np.ndarray, np.ndarray] | None = None  # body positions (F, nbody, 3), orientations (F, nbody, 4)
    ghost_poses: tuple[np.ndarray, np.ndarray] | None = None  # the same for ghost_qpos
    events: list[DockEvent] = field(default_factory=list)
    curves: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = field(default_factory=dict)  # title -> (t, series)
    summary: dict = field(default_factory=dict)


def open_folder(path: str | Path) -> dict[str, Callable[[], Recording]]:
    """The recordings in a folder, by name, each loaded on first use: {"plan": ...} for a plan,
    {"run": ...} for a tracking run, one per fault for a faults run. One-line errors otherwise."""
    d = Path(path)
    if not d.is_dir():
        raise SpacecrawlError(f"nothing to view at {d}: not a folder")
    if (d / "tracking.npz").is_file():
        return {"run": lambda: load_run(d)}
    if (d / "faults.json").is_file():
        runs = {r["name"]: d / r["name"] for r in _read_json(d / "faults.json").get("faults", [])
                if (d / r["name"] / "tracking.npz").is_file()}
        if not runs:
            raise SpacecrawlError(f"{d}/faults.json names no run with its series (tracking.npz); "
                                  "run `spacecrawl faults` again to record them")
        return {name: (lambda p=p: load_run(p)) for name, p in runs.items()}
    if (d / "plan.npz").is_file():
        return {"plan": lambda: load_plan_recording(d)}
    raise SpacecrawlError(f"nothing to view at {d}: no plan.npz, tracking.npz or faults.json")


def load_plan_recording(plan_dir: str | Path) -> Recording:
    from spacecrawl.robot.model_builder import build_model

    plan = load_track_plan(plan_dir)
    model = build_model(plan.robot, plan.surface)
    k = _frames(plan.t, 1.0 / plan.dt)
    R = euler_to_matrix(plan.base_euler[k])
    qpos = pose(plan, model, plan.base_pos[k], plan.base_euler[k], plan.ee_pos[k], plan.contact[k])
    curves = {"planned thrust and pad forces (N)": (plan.t, {
        "thrust": np.linalg.norm(plan.thrust_body, axis=-1),
        **{a: np.linalg.norm(plan.ee_force[:, i], axis=-1) for i, a in enumerate(plan.arm_names)}})}
    feet, arm = footholds(plan.ee_pos, plan.contact)
    return Recording(name=plan.name, kind="plan", plan=plan, t=plan.t[k], qpos=qpos, ghost_qpos=None,
                     model=model, poses=body_poses(model, qpos),
                     ee_pos=plan.ee_pos[k], ee_target=plan.ee_pos[k], docked=plan.contact[k],
                     force=plan.ee_force[k], thrust=np.einsum("fij,fj->fi", R, plan.thrust_body[k]),
                     body_pos=plan.base_pos[k], body_path=plan.base_pos, footholds=feet, foothold_arm=arm,
                     curves=curves, summary=_read_json(Path(plan_dir) / "plan.json", missing_ok=True))


def load_run(run_dir: str | Path) -> Recording:
    from spacecrawl.robot.model_builder import build_model

    d = Path(run_dir)
    summary = _read_json(d / "tracking.json")
    plan_dir = summary.get("plan_dir")
    if not plan_dir:
        raise SpacecrawlError(f"{d}/tracking.json does not name the plan it tracked (plan_dir); "
                              "track it again to view it")
    plan = load_track_plan(plan_dir)
    try:
        with np.load(d / "tracking.npz", allow_pickle=False) as z:
            s = {key: z[key] for key in z.files}
    except (OSError, ValueError, EOFError) as e:
        raise SpacecrawlError(f"{d}/tracking.npz is not readable ({e})") from None
    need = ("t", "qpos", "planned_base_pos", "planned_base_euler", "planned_ee_pos", "planned_contact",
            "achieved_base_pos", "achieved_base_quat", "achieved_ee_pos", "docked", "cmd_thrust")
    missing = [key for key in need if key not in s]
    if missing:
        raise SpacecrawlError(f"{d}/tracking.npz lacks {', '.join(missing)}: track it again to view it")
    ok = np.all(np.isfinite(s["qpos"]), axis=1)
    n = int(np.argmin(ok)) if not ok.all() else len(ok)  # a run that went non-finite is shown up to there
    if n < 1:
        raise SpacecrawlError(f"{d}/tracking.npz holds no finite state")
    t = s["t"][:n]
    k = _frames(t, 1.0 / float(t[1] - t[0]))
    model = build_model(plan.robot, plan.surface)
    ghost = pose(plan, model, s["planned_base_pos"][k], s["planned_base_euler"][k], s["planned_ee_pos"][k],
                 s["planned_contact"][k].astype(bool))
    R = quat_to_matrix(s["achieved_base_quat"][:n])
    cmd = np.vstack([s["cmd_thrust"], s["cmd_thrust"][-1:]])[:n]  # the command acting over each step
    thrust = np.einsum("kij,kj->ki", R, np.nan_to_num(cmd))
    force = s["dock_force"][:n] if "dock_force" in s else np.zeros_like(s["achieved_ee_pos"][:n])
    arms = tuple(str(a) for a in s.get("arm_names", plan.arm_names))
    body_err = distance_series(s["planned_base_pos"][:n], s["achieved_base_pos"][:n])
    ee_err = distance_series(s["planned_ee_pos"][:n], s["achieved_ee_pos"][:n])
    curves = {"tracking error (mm)": (t, {"body": 1e3 * body_err,
                                          **{a: 1e3 * ee_err[:, i] for i, a in enumerate(arms)}})}
    feet, arm = footholds(s["planned_ee_pos"], s["planned_contact"].astype(bool))
    name = str(s.get("controller", "run"))
    if "fault" in summary:
        name = f"{summary['fault']} ({name})"
    return Recording(name=name, kind="run", plan=plan, t=t[k], qpos=s["qpos"][k], ghost_qpos=ghost,
                     model=model, poses=body_poses(model, s["qpos"][k]), ghost_poses=body_poses(model, ghost),
                     ee_pos=s["achieved_ee_pos"][k], ee_target=s["planned_ee_pos"][k], docked=s["docked"][k].astype(bool),
                     force=np.nan_to_num(force[k]), thrust=thrust[k], body_pos=s["achieved_base_pos"][k],
                     body_path=s["planned_base_pos"][:n], footholds=feet, foothold_arm=arm,
                     events=dock_events(s, arms, n), curves=curves, summary=summary)


def pose(plan: TrackPlan, model, base_pos: np.ndarray, base_euler: np.ndarray, ee_pos: np.ndarray,
         contact: np.ndarray) -> np.ndarray:
    """(F, nq): the robot in the plan's poses, each arm solved onto its planned pad position, all
    frames in one batch (control/initial_pose.py, with no perturbation)."""
    from spacecrawl.control.initial_pose import initial_poses
    from spacecrawl.robot.kinematics import ArmKinematics
    from spacecrawl.robot.model_builder import nominal_qpos

    desc = plan.robot
    qadr = np.array([model.jnt_qposadr[model.joint(f"{a}_{j.name}").id] for a in desc.arm_names for j in desc.joints])
    F = len(base_pos)
    qpos, *_ = initial_poses(ArmKinematics(model, desc), nominal_qpos(model, desc), qadr, plan.surface,
                             base_pos, base_euler, ee_pos, contact, np.zeros((F, 3)),
                             np.zeros((F, desc.n_arms * desc.n_joints)))
    return qpos


def footholds(ee_pos: np.ndarray, contact: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The planned stance positions, (M, 3), and their arms, (M,): each contact phase's middle sample."""
    pts, arms = [], []
    for a in range(contact.shape[1]):
        c = np.concatenate([[False], contact[:, a], [False]]).astype(int)
        starts, ends = np.flatnonzero(np.diff(c) == 1), np.flatnonzero(np.diff(c) == -1)
        for s0, s1 in zip(starts, ends):
            pts.append(ee_pos[(s0 + s1 - 1) // 2, a])
            arms.append(a)
    return np.reshape(np.asarray(pts, float), (-1, 3)), np.asarray(arms, int)


def dock_events(s: dict, arms: tuple[str, ...], n: int) -> list[DockEvent]:
    """Every dock engaged, released or broken in a run's first n samples, in time order."""
    out = []
    for key, what in (("dock_engaged", "docked"), ("dock_released", "released"), ("dock_broken", "broke away")):
        if key not in s:
            continue
        ks, arm = np.nonzero(s[key][: n - 1])
        out += [DockEvent(float(s["t"][k + 1]), arms[a], what, s["achieved_ee_pos"][k + 1, a]) for k, a in zip(ks, arm)]
    return sorted(out, key=lambda e: e.t)


def _frames(t: np.ndarray, hz: float) -> np.ndarray:
    """Sample indices of the frames: every stride-th sample, and the last one."""
    stride = max(1, int(round(hz / VIEW_HZ)))
    k = np.arange(0, len(t), stride)
    return k if k[-1] == len(t) - 1 else np.append(k, len(t) - 1)


def _read_json(path: Path, missing_ok: bool = False) -> dict:
    if not path.is_file():
        if missing_ok:
            return {}
        raise SpacecrawlError(f"{path} not found")
    try:
        d = json.loads(path.read_text())
    except (ValueError, OSError) as e:
        raise SpacecrawlError(f"{path} is not readable JSON ({e})") from None
    if not isinstance(d, dict):
        raise SpacecrawlError(f"{path} is not a JSON object")
    return d
