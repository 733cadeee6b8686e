"""MuJoCo Warp under the `mujoco.batch.Batch` interface that BatchSim uses (bind, step, forward,
expand, set_const, get_data), so that the simulator's step contract (PD targets, thrusters, docks
through eq_active and mocap, feed-forward torque, events) runs unchanged on MJWarp.

Zero-copy: `bind` returns the device array itself as a torch tensor (`wp.to_torch`), so BatchSim
writes its commands into, and reads the state and sensors from, the arrays the kernels use. No host
round trip per step, on the CPU device as on a GPU. On a CUDA device the substeps of one policy
step are captured once as a CUDA graph and replayed, on a stream ordered after torch's (the
commands torch wrote are in place before the kernels read them). Needs the optional `mujoco-warp`.
"""

from __future__ import annotations

import sys

import numpy as np

from spacecrawl.errors import SpacecrawlError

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


def warp_device(name: str):
    """Warp's device `name` ("cpu", "cuda:0"), or a one-line error saying which exist."""
    _, wp = require_warp()
    try:
        return wp.get_device(name)
    except (ValueError, RuntimeError):
        have = ", ".join(str(d) for d in wp.get_devices())
        raise SpacecrawlError(f"Warp has no device '{name}' (this machine has: {have})") from None


class WarpBatch:
    """nsim worlds of one MjModel on a Warp device, behind mujoco.batch.Batch's methods."""

    def __init__(self, model, nsim: int, device: str = "cpu", graph: bool = True):
        """graph: on a CUDA device, replay each policy step's substeps as one captured CUDA graph."""
        import mujoco
        import torch

        self.mjw, self.wp = require_warp()
        self.model, self.nsim = model, nsim
        self.device = warp_device(device)
        self.torch_device = torch.device(self.wp.device_to_torch(self.device))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        with self.wp.ScopedDevice(self.device):
            self.m = self.mjw.put_model(model)
            self.d = self.mjw.put_data(model, data, nworld=nsim, nconmax=NCONMAX, njmax=NJMAX)
        self._expanded: set[str] = set()
        self._cuda = self.device.is_cuda
        self._graph_on = graph and self._cuda
        self._graphs: dict[tuple, object] = {}
        if self._cuda:
            self._stream = torch.cuda.Stream(device=self.torch_device)
            self._wp_stream = self.wp.stream_from_torch(self._stream)

    def bind(self, name: str):
        """A data field of every world as a torch tensor sharing the device array (nsim, ...)."""
        arr = getattr(self.d, name, None)
        if arr is None:
            raise SpacecrawlError(f"MuJoCo Warp's data has no field '{name}'")
        return self.wp.to_torch(arr)

    def _launch(self, fn) -> None:
        if not self._cuda:
            with self.wp.ScopedDevice(self.device):
                fn()
            return
        import torch

        self._stream.wait_stream(torch.cuda.current_stream(self.torch_device))  # torch's writes first
        with self.wp.ScopedDevice(self.device), self.wp.ScopedStream(self._wp_stream):
            fn()
        torch.cuda.current_stream(self.torch_device).wait_stream(self._stream)  # then torch's reads

    def step(self, nstep: int = 1, stage: int | None = None) -> None:
        """nstep substeps; stage mjSTAGE_VEL then makes the position- and velocity-dependent fields
        and sensors current at the new state, as mujoco.batch does (acceleration-stage sensors,
        the dock hold forces, stay those of the last substep). Without it the sensors would lag
        the state by one substep, unlike the C backend's."""
        import mujoco

        mjw, m, d = self.mjw, self.m, self.d
        current = stage is not None and stage >= mujoco.mjtStage.mjSTAGE_VEL.value

        def substeps():
            for _ in range(nstep):
                mjw.step(m, d)
            if current:
                mjw.fwd_position(m, d, factorize=False)
                mjw.sensor_pos(m, d)
                mjw.fwd_velocity(m, d)
                mjw.sensor_vel(m, d)

        if not self._graph_on:
            self._launch(substeps)
            return
        key = (nstep, current)
        if key not in self._graphs:
            # this step runs uncaptured (the kernels compile and load); the capture only records the
            # launches (it runs nothing), and later steps replay it
            self._launch(substeps)
            try:
                with self.wp.ScopedDevice(self.device), self.wp.ScopedStream(self._wp_stream):
                    with self.wp.ScopedCapture() as capture:
                        substeps()
            except Exception as e:  # noqa: BLE001  a capture failure costs speed, not correctness
                print(f"spacecrawl: CUDA graph capture failed ({type(e).__name__}: {e}); stepping without it",
                      file=sys.stderr)
                self._graph_on = False
                return
            self._graphs[key] = capture.graph
            return
        self._launch(lambda: self.wp.capture_launch(self._graphs[key]))

    def forward(self, ids=None, stage: int | None = None) -> None:
        """Every world's forward pass (MJWarp has no per-world call; the others are recomputed
        from their unchanged state)."""
        self._launch(lambda: self.mjw.forward(self.m, self.d))

    def expand(self, name: str):
        """A model field made per-world (e.g. body_mass for mass randomization), as a torch tensor
        (nsim, ...) on the device; write it, then `set_const` recomputes what derives from it."""
        dev = getattr(self.m, name)
        if name not in self._expanded:
            base = np.asarray(getattr(self.model, name), np.float32)
            tiled = np.ascontiguousarray(np.tile(base[None], (self.nsim,) + (1,) * base.ndim))
            dev = self.wp.array(tiled, dtype=dev.dtype, device=self.device)
            setattr(self.m, name, dev)
            self._expanded.add(name)
            self._graphs.clear()  # a captured graph holds the old array's address
        return self.wp.to_torch(dev)

    def set_const(self, ids=None) -> None:
        """Recompute the constants derived from the per-world model fields (every world)."""
        self._launch(lambda: self.mjw.set_const(self.m, self.d))

    def get_data(self, env: int = 0):
        import mujoco

        data = mujoco.MjData(self.model)
        for name in ("qpos", "qvel", "ctrl", "eq_active", "mocap_pos", "mocap_quat"):
            getattr(data, name)[...] = getattr(self.d, name).numpy()[env]
        mujoco.mj_forward(self.model, data)
        return data
