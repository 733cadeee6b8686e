"""The browser viewer: a viser server (three.js in the page, Python here) that plays a recording.

The scene holds the surface, the robot as the MuJoCo model's geoms (one frame node per body, moved
each frame), and for a run the plan's robot as a translucent ghost beside it; the planned body
path, footholds and the EE targets of the moment; the pads (green while docked) with their forces,
and the thrust, as arrows; dock events as labels. The panel has the time slider, play/pause and
speed, the run picker of a faults folder, layer toggles, the run's numbers and its error curves.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from spacecrawl.errors import SpacecrawlError
from spacecrawl.view.meshes import robot_meshes, surface_mesh
from spacecrawl.view.recording import Recording

SURFACE_RGB = (150, 155, 165)
GHOST_RGB, GHOST_OPACITY = (90, 160, 255), 0.3
PATH_RGB = (242, 190, 25)  # the planned body path (as in the offscreen videos)
FOOTHOLD_RGB = (90, 160, 255)
TARGET_RGB = (40, 120, 255)
PAD_DOCKED_RGB, PAD_FREE_RGB = (40, 200, 80), (120, 120, 120)
FORCE_RGB, THRUST_RGB = (230, 60, 60), (255, 140, 0)
FORCE_M_PER_N = 0.05  # arrow length per newton of pad force (a few N while docked, tens at a landing)
THRUST_M_PER_N = 0.25  # per newton of thrust: a typical 2 N reaches past the body box
FORCE_BESIDE_M = 0.1  # pad-force arrows start this far out from the pad, away from the body: the leg would hide them
SPEEDS = ("0.25", "0.5", "1", "2", "4")
CURVE_COLORS = ("#222222", "#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2")


class Viewer:
    """Serve `recordings` (name -> loader, as `recording.open_folder` gives) on host:port."""

    def __init__(self, recordings: dict[str, Callable[[], Recording]], host: str = "127.0.0.1",
                 port: int = 8080, title: str = "spacecrawl") -> None:
        try:
            import viser
        except ImportError:
            raise SpacecrawlError("spacecrawl view needs the viewer extra: pip install 'spacecrawl[view]'") from None
        if not recordings:
            raise SpacecrawlError("nothing to view")
        self._viser = viser
        self._loaders = recordings
        first = next(iter(recordings))
        self._cache: dict[str, Recording] = {first: recordings[first]()}  # a bad folder fails before serving
        self._lock = threading.RLock()
        try:
            self.server = viser.ViserServer(host=host, port=port, label=title, verbose=False)
        except OSError as e:
            raise SpacecrawlError(f"cannot serve on {host}:{port} ({e.strerror or e}); pick another --port") from None
        self.host, self.port = host, int(self.server.get_port())
        self.playing = False
        self.rec: Recording | None = None
        self._frame = 0
        self._body_nodes: list = []
        self._ghost_nodes: list = []
        self._pads: list = []
        self._curves = None
        self._build_gui(list(recordings))
        self.show(next(iter(recordings)))
        self._stop = threading.Event()
        self._player = threading.Thread(target=self._play_loop, daemon=True)
        self._player.start()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    # ------------------------------------------------------------------ GUI
    def _build_gui(self, names: list[str]) -> None:
        gui = self.server.gui
        self.run_picker = gui.add_dropdown("run", names, initial_value=names[0], visible=len(names) > 1)
        self.run_picker.on_update(lambda _: self.show(self.run_picker.value))
        self.slider = gui.add_slider("time (s)", min=0.0, max=1.0, step=0.04, initial_value=0.0)
        self.slider.on_update(lambda _: self._seek(self.slider.value))
        self.play_button = gui.add_button("play", icon=self._viser.Icon.PLAYER_PLAY)
        self.play_button.on_click(lambda _: self.set_playing(not self.playing))
        self.speed = gui.add_dropdown("speed", SPEEDS, initial_value="1")
        with gui.add_folder("layers"):
            self.show_ghost = gui.add_checkbox("plan's robot (ghost)", True)
            self.show_plan = gui.add_checkbox("body path, footholds, targets", True)
            self.show_forces = gui.add_checkbox("pad forces (beside each pad) and thrust", True)
            self.show_events = gui.add_checkbox("dock events", True)
        for box in (self.show_ghost, self.show_plan, self.show_forces, self.show_events):
            box.on_update(lambda _: self._apply_layers())
        self.info = gui.add_markdown("")
        self._curve_folder = gui.add_folder("curves")

    def set_playing(self, on: bool) -> None:
        self.playing = bool(on)
        self.play_button.label = "pause" if self.playing else "play"
        self.play_button.icon = self._viser.Icon.PLAYER_PAUSE if self.playing else self._viser.Icon.PLAYER_PLAY

    def _play_loop(self) -> None:
        period = 0.05
        while not self._stop.wait(period):
            if not self.playing or self.rec is None:
                continue
            t = self.slider.value + period * float(self.speed.value)
            if t > self.rec.t[-1]:
                t = 0.0  # loop
            self.slider.value = round(t, 2)  # moves the scene through the slider's callback

    # ------------------------------------------------------------------ scene
    def show(self, name: str) -> None:
        """Show recording `name` (loading it on first use)."""
        with self._lock:
            if name not in self._cache:
                self._cache[name] = self._loaders[name]()
            rec = self._cache[name]
            first = self.rec is None or rec.plan.robot != self.rec.plan.robot or rec.plan.surface != self.rec.plan.surface
            self.rec = rec
            if first:
                self._build_static(rec)
            self.slider.max = float(np.round(rec.t[-1], 2))
            self.slider.value = min(self.slider.value, self.slider.max)
            self._build_recording(rec)  # ends by drawing the slider's time

    def _build_static(self, rec: Recording) -> None:
        from spacecrawl.robot.model_builder import ROBOT_GEOM_GROUP

        scene = self.server.scene
        scene.reset()
        scene.set_up_direction("+z")
        model = rec.model
        V, F = surface_mesh(rec.plan.surface)
        scene.add_mesh_simple("/surface", V, F, color=SURFACE_RGB, side="double", cast_shadow=False,
                              receive_shadow=False)
        meshes = robot_meshes(model, ROBOT_GEOM_GROUP)
        bodies = sorted({m.body for m in meshes})
        self._bodies = np.array(bodies)
        self._body_nodes, self._ghost_nodes = [], []
        for b in bodies:
            self._body_nodes.append(scene.add_frame(f"/robot/b{b}", show_axes=False))
            self._ghost_nodes.append(scene.add_frame(f"/ghost/b{b}", show_axes=False))
        for j, m in enumerate(meshes):
            rgb = tuple(int(255 * c) for c in m.rgba[:3])
            scene.add_mesh_simple(f"/robot/b{m.body}/g{j}", m.vertices, m.faces, color=rgb, cast_shadow=False,
                                  receive_shadow=False)
            scene.add_mesh_simple(f"/ghost/b{m.body}/g{j}", m.vertices, m.faces, color=GHOST_RGB,
                                  opacity=GHOST_OPACITY, cast_shadow=False, receive_shadow=False)
        zeta = rec.plan.robot.n_arms
        self._pads = [scene.add_icosphere(f"/pads/{a}", radius=0.03, color=PAD_FREE_RGB) for a in range(zeta)]
        self._targets = [scene.add_icosphere(f"/plan/targets/{a}", radius=0.02, color=TARGET_RGB, opacity=0.6)
                         for a in range(zeta)]
        c = np.asarray(rec.body_path[0], float)
        self.server.initial_camera.position = tuple(c + np.array([-1.3, -1.6, 1.1]))
        self.server.initial_camera.look_at = tuple(c)

    def _build_recording(self, rec: Recording) -> None:
        scene = self.server.scene
        path = np.asarray(rec.body_path, float)[::4]
        lift = np.array([0.0, 0.0, 0.005])  # drawn just above the surface
        # the body path at the body's height, and its trace on the surface (as the offscreen videos draw it)
        trace = np.column_stack([path[:, :2], rec.plan.surface.height(path[:, 0], path[:, 1])]) + lift
        scene.add_line_segments("/plan/path", np.concatenate([np.stack([p[:-1], p[1:]], 1) for p in (path, trace)]),
                                PATH_RGB, thickness=0.01)
        if len(rec.footholds):
            scene.add_point_cloud("/plan/footholds", rec.footholds + lift, FOOTHOLD_RGB, point_size=0.05,
                                  point_shape="circle")
        else:
            scene.remove_by_name("/plan/footholds")
        scene.remove_by_name("/events")
        for i, e in enumerate(rec.events):
            scene.add_label(f"/events/e{i}", f"{e.arm} {e.what} {e.t:.2f} s", position=tuple(e.pos + [0, 0, 0.06]),
                            visible=False)
        self._event_nodes = [scene.get_handle_by_name(f"/events/e{i}") for i in range(len(rec.events))]
        s = rec.summary
        if rec.kind == "run":
            me = s.get("mean_error_m", {})
            errs = ", ".join(f"{k} {1e3 * v:.1f}" for k, v in me.items())
            lines = [f"**{rec.name}** on {rec.plan.name}", f"mean error (mm): {errs}",
                     f"dock break-aways {s.get('dock_breakaways', 0)}, body collision {s.get('body_collision', False)}, "
                     f"peak dock force {s.get('peak_dock_force_N', float('nan')):.1f} N"]
        else:
            lines = [f"**plan {rec.name}**", f"{rec.t[-1]:.1f} s, cost {s.get('cost', float('nan')):.4g}, "
                     f"{s.get('iterations', '?')} iterations, {s.get('status', '')}"]
        lines.append(f"{len(rec.events)} dock events" if rec.kind == "run" else f"{len(rec.footholds)} footholds")
        self.info.content = "  \n".join(lines)
        if self._curves is not None:
            self._curves.remove()
        (title, (t, series)), = list(rec.curves.items())[:1] or [("", (np.zeros(1), {}))]
        uplot = self._viser.uplot
        with self._curve_folder:
            self._curves = self.server.gui.add_uplot(
                data=(np.asarray(t, float), *[np.nan_to_num(np.asarray(y, float)) for y in series.values()]),
                series=(uplot.Series(label="t (s)"), *[uplot.Series(label=k, stroke=CURVE_COLORS[i % len(CURVE_COLORS)],
                                                                    width=1.5) for i, k in enumerate(series)]),
                title=title, aspect=1.6)
        self._apply_layers()

    def _apply_layers(self) -> None:
        rec = self.rec
        ghost = self.show_ghost.value and rec is not None and rec.ghost_qpos is not None
        for n in self._ghost_nodes:
            n.visible = ghost
        for name in ("/plan/path", "/plan/footholds"):
            h = self.server.scene.get_handle_by_name(name)
            if h is not None:
                h.visible = self.show_plan.value
        for n in self._targets:
            n.visible = self.show_plan.value
        self._seek(self.slider.value)

    def seek(self, t: float) -> None:
        """Move the time slider to t (seconds), as a user dragging it would."""
        if self.rec is not None:
            self.slider.value = float(np.clip(round(t, 2), 0.0, self.slider.max))

    def wait_for_client(self, timeout: float = 30.0) -> bool:
        """True once a browser has connected (within timeout seconds)."""
        t_end = time.monotonic() + timeout
        while not self.server.get_clients():
            if time.monotonic() > t_end:
                return False
            time.sleep(0.1)
        return True

    def set_robot_visible(self, on: bool) -> None:
        """Show or hide the solid robot (what the browser test compares against)."""
        for n in self._body_nodes:
            n.visible = bool(on)

    def _seek(self, t: float) -> None:
        rec = self.rec
        if rec is None or not self._body_nodes:
            return
        with self._lock:
            f = int(np.clip(np.searchsorted(rec.t, t - 1e-9), 0, len(rec.t) - 1))
            self._frame = f
            (pos, quat), ghost = rec.poses, rec.ghost_poses
            with self.server.atomic():
                for i, b in enumerate(self._bodies):
                    self._body_nodes[i].position, self._body_nodes[i].wxyz = pos[f, b], quat[f, b]
                    if ghost is not None:
                        self._ghost_nodes[i].position, self._ghost_nodes[i].wxyz = ghost[0][f, b], ghost[1][f, b]
                for a, pad in enumerate(self._pads):
                    pad.position = rec.ee_pos[f, a]
                    pad.color = PAD_DOCKED_RGB if rec.docked[f, a] else PAD_FREE_RGB
                    self._targets[a].position = rec.ee_target[f, a]
                self._draw_vectors(rec, f)
                for e, node in zip(rec.events, self._event_nodes):
                    node.visible = self.show_events.value and e.t <= rec.t[f] < e.t + 2.0  # shown for 2 s

    def _draw_vectors(self, rec: Recording, f: int) -> None:
        scene = self.server.scene
        if not self.show_forces.value:
            scene.remove_by_name("/forces")
            scene.remove_by_name("/thrust")
            return
        out = rec.ee_pos[f] - rec.body_pos[f]
        out[:, 2] = 0.0
        start = rec.ee_pos[f] + FORCE_BESIDE_M * out / np.maximum(np.linalg.norm(out, axis=-1, keepdims=True), 1e-9)
        tip = start + FORCE_M_PER_N * rec.force[f]
        keep = np.linalg.norm(rec.force[f], axis=-1) > 0.05
        if keep.any():
            scene.add_arrows("/forces", np.stack([start[keep], tip[keep]], 1), FORCE_RGB, shaft_radius=0.008,
                             head_radius=0.02, head_length=0.04)
        else:
            scene.remove_by_name("/forces")
        if np.linalg.norm(rec.thrust[f]) > 0.05:
            b = rec.body_pos[f]
            scene.add_arrows("/thrust", np.stack([b, b + THRUST_M_PER_N * rec.thrust[f]])[None], THRUST_RGB,
                             shaft_radius=0.01, head_radius=0.025, head_length=0.05)
        else:
            scene.remove_by_name("/thrust")

    # ------------------------------------------------------------------ lifetime
    def serve_forever(self) -> None:
        """Serve until interrupted (Ctrl-C, SIGINT): the normal way to stop a viewer."""
        print(f"spacecrawl view: open {self.url} in a browser (Ctrl-C to stop)", flush=True)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            print("spacecrawl view: stopped", flush=True)
        finally:
            self.close()

    def close(self) -> None:
        self._stop.set()
        self.server.stop()
