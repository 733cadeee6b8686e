"""What the policy tracks: body pose and EE positions over time, with the gait (which EEs dock).

- `Targets`: the targets at one time, as the observation (learn/observations.py) reads them.
- `CrawlTargets`: synthetic crawl motions generated in closed form, written into plans by
  learn/crawl_library.py (the training environment's "crawl" target source),
  shaped like the planner's output: the body glides by a minimum-jerk profile towards a goal
  displaced by up to the curriculum's range, and the arms step one at a time (three docked, one
  swinging, the paper's gait) to footholds near their nominal position under the future body
  pose, offset by up to `ee_range` (the paper's 0.2 m EE target sphere). An optional share of
  episodes starts 0.5 m above the surface with all docks open (case 2: approach, land, crawl).
  The paper trained on piecewise-constant random targets instead because its planner took 10 s
  per plan; continuous crawl targets with a gait are what deployment feeds, which removes the
  train/deploy mismatch the paper reports as lag.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spacecrawl.geometry import euler_to_matrix
from spacecrawl.plan.targets import Targets
from spacecrawl.surface import Surface


def _minjerk(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk blend 0 -> 1 on s in [0, 1] (clipped) and its first and second d/ds."""
    inside = (s > 0) & (s < 1)
    s = np.clip(s, 0.0, 1.0)
    return (s ** 3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2,
            np.where(inside, 60 * s - 180 * s * s + 120 * s ** 3, 0.0))


@dataclass(frozen=True)
class CrawlParams:
    episode_s: float = 15.0
    cycle_s: float = 4.0  # every arm steps once per cycle, one after the other
    swing_s: float = 0.8  # of each arm's cycle_s / zeta slot
    swing_height: float = 0.08
    ee_range: float = 0.2  # foothold offset from nominal (paper: 0.2 m EE targets)
    yaw_range: float = 0.2  # rad, at the largest body range
    height_range: float = 0.05  # m, body height change at the largest body range
    max_body_range: float = 1.0  # m: the curriculum's ceiling
    approach_share: float = 0.0  # episodes that start above the surface, docks open (case 2)
    approach_height: float = 0.5
    approach_s: float = 7.0  # 0.5 m descent within the 20 N -z thruster (m a_peak = 250 * 5.77 * 0.5 / 7^2 = 15 N)
    robot: str = "reference"  # the robot config the crawls are drawn for (learn/crawl_library.py)
    plans_per_level: int = 32  # crawls drawn per curriculum level, once per run (learn/crawl_library.py)


class CrawlTargets:
    """Closed-form crawl motions for N environments (see the module docstring)."""

    def __init__(self, n_envs: int, nominal_ee: np.ndarray, surface: Surface, params: CrawlParams,
                 rng: np.random.Generator):
        self.n, self.zeta = n_envs, nominal_ee.shape[0]
        self.nominal_ee = nominal_ee  # (zeta, 3) body frame
        self.surface, self.p, self.rng = surface, params, rng
        self.n_steps = int(np.ceil(params.episode_s / params.cycle_s)) + 1
        self.order = np.arange(self.zeta)[[0, 3, 2, 1]] if self.zeta == 4 else np.arange(self.zeta)  # LF, RH, RF, LH
        self.p0 = np.zeros((n_envs, 3))
        self.disp = np.zeros((n_envs, 3))
        self.yaw0 = np.zeros(n_envs)
        self.dyaw = np.zeros(n_envs)
        self.t_crawl = np.zeros(n_envs)  # crawl (and the body glide) starts here
        self.approach = np.zeros(n_envs, bool)
        self.footholds = np.zeros((n_envs, self.zeta, self.n_steps + 1, 3))
        self.swing_start = np.zeros((self.zeta, self.n_steps))  # relative to t_crawl, same for all envs

        slot = params.cycle_s / self.zeta
        for rank, arm in enumerate(self.order):
            self.swing_start[arm] = 0.5 + rank * slot + params.cycle_s * np.arange(self.n_steps)

    def reset(self, ids: np.ndarray, base_pos: np.ndarray, yaw: np.ndarray, ee_pos: np.ndarray,
              body_range: float, approach: np.ndarray | None = None) -> None:
        """New motions for envs `ids`, starting from their reset state (base_pos (n,3), yaw (n,),
        ee_pos (n,zeta,3) in O). `body_range` is the curriculum's body displacement range (m);
        `approach` (n,) marks episodes that start approach_height up with docks open (default:
        drawn with probability approach_share)."""
        p, rng, n = self.p, self.rng, len(ids)
        frac = body_range / p.max_body_range if p.max_body_range > 0 else 0.0
        r = body_range * np.sqrt(rng.uniform(size=n))
        phi = rng.uniform(-np.pi, np.pi, n)
        self.p0[ids] = base_pos
        self.disp[ids] = np.stack([r * np.cos(phi), r * np.sin(phi),
                                   rng.uniform(-1, 1, n) * p.height_range * frac], -1)
        self.yaw0[ids] = yaw
        self.dyaw[ids] = rng.uniform(-1, 1, n) * p.yaw_range * frac
        appr = rng.uniform(size=n) < p.approach_share if approach is None else np.asarray(approach, bool)
        self.approach[ids] = appr
        self.t_crawl[ids] = np.where(appr, p.approach_s, 0.0)
        # Approach episodes reset the body approach_height up; p0 is where it lands.
        self.p0[ids, 2] = base_pos[:, 2] - np.where(appr, p.approach_height, 0.0)

        # Footholds: the first is where each EE is now (on the surface below it), or for an
        # approach the nominal stance under the landed body; later ones near the nominal stance
        # under the body half a cycle after touchdown.
        fh = np.zeros((n, self.zeta, self.n_steps + 1, 3))
        land = self._nominal_world(ids, self.t_crawl[ids])
        fh[:, :, 0] = np.where(appr[:, None, None], land, ee_pos)
        for k in range(self.n_steps):
            t_land = self.t_crawl[ids][:, None] + self.swing_start[None, :, k] + p.swing_s + 0.5 * p.cycle_s
            nom = np.stack([self._nominal_world(ids, t_land[:, a])[:, a] for a in range(self.zeta)], 1)
            rho = p.ee_range * np.sqrt(rng.uniform(size=(n, self.zeta)))
            ang = rng.uniform(-np.pi, np.pi, (n, self.zeta))
            fh[:, :, k + 1, 0] = nom[..., 0] + rho * np.cos(ang)
            fh[:, :, k + 1, 1] = nom[..., 1] + rho * np.sin(ang)
        fh[..., 2] = self.surface.height(fh[..., 0], fh[..., 1])
        self.footholds[ids] = fh

    def _body(self, ids: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Body position (n,3), yaw (n,), velocity and acceleration (n,3) of envs ids at times t (n,)."""
        p = self.p
        t_app = np.where(self.approach[ids], p.approach_s, 1.0)
        sa, dsa, ddsa = _minjerk(t / t_app)
        descent = np.where(self.approach[ids], p.approach_height, 0.0)
        dur = np.maximum(p.episode_s - self.t_crawl[ids] - 1.0, 1.0)
        s, ds, dds = _minjerk((t - self.t_crawl[ids]) / dur)
        pos = self.p0[ids] + s[:, None] * self.disp[ids]
        pos[:, 2] += descent * (1.0 - sa)
        vel = (ds / dur)[:, None] * self.disp[ids]
        vel[:, 2] -= descent * dsa / t_app
        acc = (dds / dur ** 2)[:, None] * self.disp[ids]
        acc[:, 2] -= descent * ddsa / t_app ** 2
        return pos, self.yaw0[ids] + s * self.dyaw[ids], vel, acc

    def _nominal_world(self, ids: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Nominal EE positions (n, zeta, 3) under the body target at times t, on the surface."""
        pos, yaw, _, _ = self._body(ids, t)
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        x = pos[:, None, 0] + c * self.nominal_ee[:, 0] - s * self.nominal_ee[:, 1]
        y = pos[:, None, 1] + s * self.nominal_ee[:, 0] + c * self.nominal_ee[:, 1]
        return np.stack([x, y, self.surface.height(x, y)], -1)

    def sample(self, t: np.ndarray, ids: np.ndarray | None = None) -> Targets:
        """Targets at times t (n,) for envs ids (all if None)."""
        ids = np.arange(self.n) if ids is None else ids
        p = self.p
        pos, yaw, vel, acc = self._body(ids, t)
        rot = euler_to_matrix(np.stack([np.zeros_like(yaw), np.zeros_like(yaw), yaw], -1))
        tc = (t - self.t_crawl[ids])[:, None]  # (n, 1)
        # Per arm: how many swings have ended, and whether one is under way.
        started = (tc[:, :, None] >= self.swing_start[None]).sum(-1)  # (n, zeta)
        k = np.maximum(started - 1, 0)
        t_sw = np.take_along_axis(np.broadcast_to(self.swing_start, (len(ids),) + self.swing_start.shape),
                                  k[..., None], -1)[..., 0]
        phase = np.where(started > 0, (tc - t_sw) / p.swing_s, 2.0)
        swinging = (phase >= 0) & (phase < 1)
        fh = self.footholds[ids]
        idx = np.minimum(started, self.n_steps)  # footholds reached after `started` swings
        start_fh = np.take_along_axis(fh, np.maximum(idx - 1, 0)[..., None, None], 2)[:, :, 0]
        end_fh = np.take_along_axis(fh, idx[..., None, None], 2)[:, :, 0]
        s, _, _ = _minjerk(phase)
        ee = np.where(swinging[..., None], start_fh + s[..., None] * (end_fh - start_fh), end_fh)
        ee[..., 2] += np.where(swinging, 4 * p.swing_height * phase * (1 - phase), 0.0)
        contact = ~swinging
        # Approach: until touchdown the EEs hold their nominal stance under the descending body, undocked.
        if self.approach[ids].any():
            flying = self.approach[ids] & (t < self.t_crawl[ids])
            c, sn = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
            nom = np.stack([pos[:, None, 0] + c * self.nominal_ee[:, 0] - sn * self.nominal_ee[:, 1],
                            pos[:, None, 1] + sn * self.nominal_ee[:, 0] + c * self.nominal_ee[:, 1],
                            pos[:, None, 2] + self.nominal_ee[:, 2]], -1)
            ee = np.where(flying[:, None, None], nom, ee)
            contact = contact & ~flying[:, None]
        return Targets(base_pos=pos, base_rot=rot, base_vel=vel, ee_pos=ee, contact=contact, t=t, base_acc=acc)
