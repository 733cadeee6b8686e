"""MuJoCo Warp under the `mujoco.batch.Batch` interface that BatchSim uses (bind, step, forward,
get_data), so the simulator's step contract (PD targets, thrusters, docks through eq_active and
mocap, feed-forward torque, events) runs unchanged on MJWarp.

This first version keeps host (NumPy) mirrors of the bound fields: before a step the inputs are
copied to the device, after it the state and sensors come back. That is what the parity tests need
on the warp CPU device; the zero-copy GPU path (tensors on the device, no host round trip per step)
is the next step of the GPU backend. Needs the optional `mujoco-warp` package.
"""

from __future__ import annotations

import numpy as np

from spacecrawl.errors import SpacecrawlError

# bound fields the simulator writes (copied to the device before a step or forward pass)
INPUTS = ("qpos", "qvel", "ctrl", "eq_active", "mocap_pos", "mocap_quat", "xfrc_applied", "qfrc_applied", "time")
# fields it reads (copied back after)
OUTPUTS = ("qpos", "qvel", "sensordata", "time", "qfrc_actuator")
NJMAX = 512  # constraint rows per world: 4 welds (24) and the pad and link contacts, with room
NCONMAX = 64  # contacts per world


def require_warp():
    """MuJoCo Warp's modules (mujoco_warp, warp), or a one-line error naming the extra."""
    try:
        import warp as wp
        wp.config.log_level = wp.LOG_WARNING  # before MJWarp loads its kernels: no line per kernel module
        import mujoco_warp as mjw
    except ImportError:
        raise SpacecrawlError("the warp backend needs MuJoCo Warp: pip install -e '.[warp]' "
                              "(mujoco-warp 4.0.0, matching mujoco 4.0.0)") from None
    return mjw, wp


class WarpBatch:
    """nsim worlds of one MjModel on a Warp device, behind mujoco.batch.Batch's methods."""

    def __init__(self, model, nsim: int, device: str = "cpu"):
        import mujoco

        self.mjw, self.wp = require_warp()
        self.model, self.nsim, self.device = model, nsim, device
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        with self.wp.ScopedDevice(device):
            self.m = self.mjw.put_model(model)
            self.d = self.mjw.put_data(model, data, nworld=nsim, nconmax=NCONMAX, njmax=NJMAX)
        self._host: dict[str, np.ndarray] = {}
        self._dtype: dict[str, np.dtype] = {}
        self._model_host: dict[str, np.ndarray] = {}  # per-world model fields (expand)

    def bind(self, name: str) -> np.ndarray:
        """A host array (nsim, ...) of a data field, kept in step with the device at step and forward."""
        if name not in self._host:
            if name not in INPUTS and name not in OUTPUTS:
                raise SpacecrawlError(f"the warp backend does not expose '{name}' yet")
            dev = getattr(self.d, name).numpy()
            self._dtype[name] = dev.dtype
            self._host[name] = dev.astype(bool if dev.dtype == bool else float)
        return self._host[name]

    def _upload(self) -> None:
        for name in INPUTS:
            if name in self._host:
                getattr(self.d, name).assign(self._host[name].astype(self._dtype[name]))

    def _download(self) -> None:
        for name in OUTPUTS:
            if name in self._host:
                self._host[name][...] = getattr(self.d, name).numpy()

    def step(self, nstep: int = 1, stage: int | None = None) -> None:
        self._upload()
        with self.wp.ScopedDevice(self.device):
            for _ in range(nstep):
                self.mjw.step(self.m, self.d)
        self._download()

    def forward(self, ids=None, stage: int | None = None) -> None:
        """Every world's forward pass (MJWarp has no per-world call; the others are recomputed
        from their unchanged state)."""
        self._upload()
        with self.wp.ScopedDevice(self.device):
            self.mjw.forward(self.m, self.d)
        self._download()

    def expand(self, name: str) -> np.ndarray:
        """A model field made per-world (e.g. body_mass for mass randomization): a host array
        (nsim, ...) that set_const sends to the device."""
        if name not in self._model_host:
            base = np.asarray(getattr(self.model, name), float)
            self._model_host[name] = np.tile(base[None], (self.nsim,) + (1,) * base.ndim)
            dev = getattr(self.m, name)
            setattr(self.m, name, self.wp.array(self._model_host[name].astype(np.float32), dtype=dev.dtype,
                                                device=self.device))
        return self._model_host[name]

    def set_const(self, ids=None) -> None:
        """Send the per-world model fields to the device and recompute the constants derived from them."""
        for name, host in self._model_host.items():
            getattr(self.m, name).assign(host.astype(np.float32))
        with self.wp.ScopedDevice(self.device):
            self.mjw.set_const(self.m, self.d)

    def get_data(self, env: int = 0):
        import mujoco

        data = mujoco.MjData(self.model)
        for name in ("qpos", "qvel", "ctrl", "eq_active", "mocap_pos", "mocap_quat"):
            getattr(data, name)[...] = getattr(self.d, name).numpy()[env]
        mujoco.mj_forward(self.model, data)
        return data
