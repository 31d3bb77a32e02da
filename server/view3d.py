"""The 3D view: a viser scene of the bench, animated.

viser runs its own HTTP + websocket server on its own port (the page embeds it in an
iframe). The rig's parts, sizes and places come from :mod:`server.rig3d` (the active
parameter set proportions them): the A-frame with the pivot axle and the swing drive, the
swing with its platform and centre of mass, the inverted pendulum (arm and steel mass), the
belt from the pendulum's pulley to the magnetic spring's, the spring (its housing coloured
by its deflection theta_mag = N_2 theta_rel - theta_s, a needle showing it), and the
generator with its gearbox on the pendulum shaft (coloured by the generator torque, when
the trajectory carries it). The drive motor is coloured by the swing torque likewise.

A scene holds the simulated trajectory (solid) and optionally the measured one (a
translucent ghost); where the ghost parts from the model by more than three noise-floor
standard deviations of an angle (``floor``, rad), its pendulum turns red and a line joins
the two masses. Play, pause, a time slider and a speed control sit in viser's own panel;
the API drives the same controls (:meth:`View3D.control`) and reads where the view is
(:meth:`View3D.state`), which is how the page's plots follow it.
"""

from __future__ import annotations

import collections
import math
import threading
import time

import numpy as np

from . import rig3d

__all__ = ["View3D"]

#: divergence (in noise-floor standard deviations) above which the ghost is highlighted
PARTS_AT_SIGMA = 3.0
_Y = np.array([0.0, 1.0, 0.0])


def _rot_y(angle: float):
    import viser.transforms as tf

    return tf.SO3.from_y_radians(float(-angle)).wxyz


def _along_y():
    """The rotation that turns viser's cylinder axis (z) onto y (an axle)."""
    import viser.transforms as tf

    return tf.SO3.from_x_radians(math.pi / 2).wxyz


class View3D:
    """One viser server; :meth:`show` replaces what it animates."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, fps: float = 30.0):
        try:
            import viser
        except ImportError:
            raise RuntimeError("the 3D view needs viser, an optional part of ipwec: pip "
                               "install 'ipwec[view3d]' (the API and the dashboard work "
                               "without it)") from None

        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.gui.configure_theme(show_logo=False, show_share_button=False,
                                        control_width="small")
        self.host = host
        self.port = int(self.server.get_port())
        self.fps = fps
        # reentrant: setting a GUI value from the animation loop (which holds the lock) can
        # run that value's on_update callback in the same thread, and it takes the lock too
        self.lock = threading.RLock()
        self.t = np.zeros(1)
        self.angles = {"sim": np.zeros((1, 2)), "meas": None}
        self.inputs: dict[str, np.ndarray] = {}
        self.peaks: dict[str, float] = {}
        self.parted: np.ndarray | None = None  # (n, 2) divergence, floor sd
        self.geom = rig3d.rig_geometry("system")
        self.config = "system"
        self.time = 0.0
        self.playing = False
        self.speed = 1.0
        self.frames_drawn = 0
        # (when, value) of the slider values the animation pushed to the browsers lately
        self._pushed: collections.deque[tuple[float, float]] = collections.deque(maxlen=600)
        self._readout_at = 0.0
        self._build_gui()
        self._build_scene()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="ipwec-view3d", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    # ---- scene -------------------------------------------------------------------------
    def _build_gui(self):
        gui = self.server.gui
        self.title = gui.add_markdown("**ipwec**: no trajectory yet")
        self.readout = gui.add_markdown("")
        self.play_btn = gui.add_button("Play / pause")
        self.slider = gui.add_slider("time, s", min=0.0, max=1.0, step=0.01, initial_value=0.0)
        self.speed_in = gui.add_slider("speed", min=0.1, max=10.0, step=0.1, initial_value=1.0)
        self.ghost_box = gui.add_checkbox("show measured (ghost)", True)

        @self.play_btn.on_click
        def _(_evt):
            with self.lock:
                self.playing = not self.playing

        @self.slider.on_update
        def _(evt):
            # only a person's move of viser's own slider seeks: the server's own assignments
            # (evt.client is None) have set the time already, and a browser that lags behind
            # the animation can send back a value this loop pushed while playing, which would
            # undo a seek that came after it
            value = float(self.slider.value)
            with self.lock:
                if evt.client is None or self.playing or self._echo(value):
                    return
                self.time = value

        @self.speed_in.on_update
        def _(_evt):
            with self.lock:
                self.speed = float(self.speed_in.value)

    def _axle(self, name, radius, length, color, position, opacity=None):
        return self.server.scene.add_cylinder(name, radius=radius, height=length, color=color,
                                              opacity=opacity, wxyz=_along_y(),
                                              position=position)

    def _frame_and_drive(self):
        """The fixed A-frame, the pivot axle and the swing drive motor."""
        sc, g = self.server.scene, self.geom
        w, zg, d = g["frame_half_width"], g["ground_z"], g["half_depth"]
        legs = [[(-w, y, zg), (0.0, y, 0.0)] for y in (-d, d)]
        legs += [[(w, y, zg), (0.0, y, 0.0)] for y in (-d, d)]
        legs += [[(-w, y, zg), (w, y, zg)] for y in (-d, d)]
        sc.add_line_segments("/frame/legs", np.asarray(legs), colors=(90, 90, 95),
                             thickness=0.018)
        sc.add_box("/frame/base", color=(200, 200, 205), dimensions=(2.4 * w, 2.4 * d, 0.01),
                   position=(0.0, 0.0, zg - 0.005))
        self._axle("/frame/axle", 0.012, 2 * d + 0.04, (60, 60, 60), (0.0, 0.0, 0.0))
        self.drive = self._axle("/frame/drive", 0.05, 0.1, (150, 150, 150),
                                (0.0, -d - 0.07, 0.0))

    def _swing(self, root, opacity, color):
        sc, g = self.server.scene, self.geom
        a, d = g["a"], 0.8 * g["half_depth"]
        swing = sc.add_frame(f"{root}/swing", show_axes=False)
        sc.add_line_segments(f"{root}/swing/hangers", np.asarray(
            [[(0.0, y, 0.0), (0.0, y, -a)] for y in (-d, d)]), colors=color, thickness=0.014)
        width, thick = g["platform"]
        sc.add_box(f"{root}/swing/platform", color=color, opacity=opacity,
                   dimensions=(width, 2 * d, thick),
                   position=(g["pin"][0] + g["spring_center"][0], 0.0, -a - thick))
        cx, cz = g["swing_com"]
        sc.add_icosphere(f"{root}/swing/com", radius=g["swing_com_radius"], color=color,
                         opacity=opacity, position=(cx, 0.0, cz))
        return swing

    def _pendulum(self, root, opacity, color):
        sc, g = self.server.scene, self.geom
        px, pz = g["pin"]
        pend = sc.add_frame(f"{root}/swing/pendulum", show_axes=False, position=(px, 0.0, pz))
        arm = g["arm_length"]
        sc.add_box(f"{root}/swing/pendulum/arm", color=color, opacity=opacity,
                   dimensions=(0.02, 0.03, arm), position=(0.0, 0.0, arm / 2))
        cube = g["mass_cube"]
        mass = sc.add_box(f"{root}/swing/pendulum/mass", color=color, opacity=opacity,
                          dimensions=(cube, cube, cube), position=(0.0, 0.0, g["r_2"]))
        return pend, mass

    def _transmission(self):
        """Pulleys, belt, magnetic spring, gearbox and generator (in the swing frame)."""
        sc, g = self.server.scene, self.geom
        px, pz = g["pin"]
        sx, sz = g["spring_center"]
        yb = -0.09  # the belt's plane
        self._axle("/rig/swing/pendulum/shaft", 0.01, 0.46, (70, 70, 70), (0.0, 0.0, 0.0))
        self._axle("/rig/swing/pendulum/pulley", g["pulley"], 0.015, (40, 40, 40),
                   (0.0, yb, 0.0))
        sc.add_box("/rig/swing/pendulum/pulley_mark", color=(250, 250, 250),
                   dimensions=(0.004, 0.018, g["pulley"]),
                   position=(0.0, yb, g["pulley"] / 2))
        belt = g["belt"]
        pts = np.stack([np.column_stack([r[:, 0], np.full(2, yb), r[:, 1]]) for r in belt])
        sc.add_line_segments("/rig/swing/belt", pts, colors=(25, 25, 25), thickness=0.006)
        rotor = sc.add_frame("/rig/swing/spring_rotor", show_axes=False,
                             position=(sx, 0.0, sz))
        self._axle("/rig/swing/spring_rotor/pulley", g["spring_pulley"], 0.015, (40, 40, 40),
                   (0.0, yb, 0.0))
        sc.add_frame("/rig/swing/spring_rotor/needle", show_axes=False,
                     wxyz=_rot_y(-g["theta_s"]))
        r = g["spring_radius"]
        sc.add_box("/rig/swing/spring_rotor/needle/bar", color=(250, 250, 250),
                   dimensions=(0.006, 0.01, 0.9 * r), position=(0.0, -0.205, 0.45 * r))
        self.spring = self._axle("/rig/swing/spring", r, 0.09, rig3d.deflection_color(0.0),
                                 (sx, -0.155, sz))
        sc.add_box("/rig/swing/spring_zero", color=(30, 30, 30),
                   dimensions=(0.004, 0.01, 0.25 * r), position=(sx, -0.202, sz + 0.87 * r))
        self._axle("/rig/swing/gearbox", 0.035, 0.06, (120, 120, 130), (px, 0.13, pz))
        self.generator = self._axle("/rig/swing/generator", 0.055, 0.11, (150, 150, 150),
                                    (px, 0.215, pz))
        return rotor

    def _build_scene(self):
        sc = self.server.scene
        sc.reset()
        self._frame_and_drive()
        swing = self._swing("/rig", None, (70, 120, 200))
        pend, mass = self._pendulum("/rig", None, (215, 95, 45))
        rotor = self._transmission()
        gswing = self._swing("/ghost", 0.25, (130, 130, 130))
        gpend, gmass = self._pendulum("/ghost", 0.3, (130, 130, 130))
        self.parts_line = sc.add_line_segments(
            "/parts", np.zeros((1, 2, 3)), colors=(220, 30, 30), thickness=0.008,
            visible=False)
        self.handles = {"sim": (swing, pend, mass), "meas": (gswing, gpend, gmass),
                        "rotor": rotor}
        self._pose(0)

    # ---- data --------------------------------------------------------------------------
    def show(self, config: str, t, simulated: dict, measured: dict | None = None,
             params: dict | None = None, title: str = "", inputs: dict | None = None,
             floor: dict | None = None) -> int:
        """Animate this trajectory (angles in rad; ``inputs`` tau_swing and tau_gen in
        N m; ``floor``: each angle's noise-floor standard deviation, rad); returns the
        number of frames."""
        t = np.asarray(t, dtype=float)
        n = t.size

        def series(d, name):
            v = np.asarray(d.get(name, np.zeros(n)), dtype=float)
            if v.size != n:
                raise ValueError(f"{name}: {v.size} samples, but t has {n}: every series "
                                 "must have as many samples as t")
            return v

        def angles(d):
            return np.stack([series(d, "theta_swing"), series(d, "theta_rel")], axis=1)

        sim = angles(simulated)
        meas = angles(measured) if measured else None
        tau = {k: series(inputs, k) for k in ("tau_swing", "tau_gen") if k in (inputs or {})}
        with self.lock:
            self.t, self.config = t, config
            self.angles = {"sim": sim, "meas": meas}
            self.inputs = tau
            self.peaks = {k: float(np.max(np.abs(v))) for k, v in tau.items()}
            self.parted = rig3d.divergence(sim, meas, floor) if meas is not None else None
            self.geom = rig3d.rig_geometry(config, params)
            self.time = float(t[0]) if n else 0.0
            self.playing = True
            self._build_scene()
            self.slider.min = float(t[0]) if n else 0.0
            self.slider.max = float(t[-1]) if n > 1 else 1.0
            self.title.content = f"**{config}**: {title or 'trajectory'} ({n} samples)"
            self.handles["meas"][0].visible = meas is not None
        return int(n)

    def control(self, action: str | None = None, time_s: float | None = None,
                speed: float | None = None) -> dict:
        with self.lock:
            if action == "play":
                self.playing = True
            elif action == "pause":
                self.playing = False
            if time_s is not None:
                self.time = float(time_s)
                self.slider.value = self.time
            if speed is not None:
                self.speed = float(speed)
            return self.state()

    def _echo(self, value: float, within_s: float = 5.0) -> bool:
        """Whether a slider value from a browser is one the animation pushed in the last
        few seconds (to the slider's 0.01 s step): an echo, not a person's seek."""
        now = time.monotonic()
        return any(now - at < within_s and abs(v - value) <= 0.006 for at, v in self._pushed)

    def state(self) -> dict:
        """Where the view is: playing, time (s), speed and the trajectory's time span."""
        with self.lock:
            t0 = float(self.t[0]) if self.t.size else 0.0
            return {"playing": self.playing, "time": self.time, "speed": self.speed,
                    "t_start": t0, "t_end": float(self.t[-1]) if self.t.size else t0,
                    "frames": int(self.t.size)}

    # ---- animation ---------------------------------------------------------------------
    def _index(self) -> tuple[int, float]:
        """The sample at or after the view's time, and how far the time is towards it
        from the one before (0-1): a decimated trajectory plays smoothly in between."""
        t = self.t
        if t.size < 2:
            return 0, 1.0
        k = int(np.clip(np.searchsorted(t, self.time), 1, t.size - 1))
        span = t[k] - t[k - 1]
        return k, float(np.clip((self.time - t[k - 1]) / span, 0.0, 1.0)) if span > 0 else 1.0

    def _angles_at(self, key: str, k: int, w: float = 1.0) -> tuple[float, float] | None:
        ang = self.angles.get(key)
        if ang is None or ang.shape[0] == 0:
            return None
        k = min(k, ang.shape[0] - 1)
        row = ang[k] if k == 0 or w >= 1.0 else ang[k - 1] + w * (ang[k] - ang[k - 1])
        th_sw = float(row[0]) if self.config != "pendulum" else 0.0
        th_rel = float(row[1]) if self.config != "swing" else 0.0
        return th_sw, th_rel

    def _pose(self, k: int, w: float = 1.0):
        poses = {key: self._angles_at(key, k, w) for key in ("sim", "meas")}
        for key, pose in poses.items():
            if pose is not None:
                swing, pend, _ = self.handles[key]
                swing.wxyz, pend.wxyz = _rot_y(pose[0]), _rot_y(pose[1])
        th_sw, th_rel = poses["sim"] or (0.0, 0.0)
        g = self.geom
        self.handles["rotor"].wxyz = _rot_y(g["N_2"] * th_rel)
        th_mag = g["N_2"] * th_rel - g["theta_s"]
        self.spring.color = rig3d.deflection_color(th_mag)
        tau = {key: float(v[min(k, v.size - 1)]) for key, v in self.inputs.items()}
        if "tau_gen" in tau:
            self.generator.color = rig3d.torque_color(tau["tau_gen"], self.peaks["tau_gen"])
        if "tau_swing" in tau:
            self.drive.color = rig3d.torque_color(tau["tau_swing"], self.peaks["tau_swing"])
        sig = self._parted_at(k, poses)
        self._readout(k, th_mag, tau, sig)

    def _parted_at(self, k: int, poses) -> float | None:
        """Highlight the ghost where it parts from the model; the larger divergence in
        floor standard deviations (None without a floor)."""
        gmass = self.handles["meas"][2]
        if self.parted is None or poses["meas"] is None:
            self.parts_line.visible = False
            return None
        row = self.parted[min(k, self.parted.shape[0] - 1)]
        sig = float(np.nanmax(row)) if np.isfinite(row).any() else None
        parts = sig is not None and sig > PARTS_AT_SIGMA
        gmass.color = (220, 40, 40) if parts else (130, 130, 130)
        if parts:
            (x1, z1), (x2, z2) = (rig3d.bob_position(self.geom, *poses["sim"]),
                                  rig3d.bob_position(self.geom, *poses["meas"]))
            self.parts_line.points = np.array([[[x1, 0.0, z1], [x2, 0.0, z2]]])
        self.parts_line.visible = bool(parts)
        return sig

    def _readout(self, k: int, th_mag: float, tau: dict, sig: float | None):
        """The panel's numbers, five times a second (markdown is costly to re-render)."""
        now = time.monotonic()
        if now - self._readout_at < 0.2:
            return
        self._readout_at = now
        tt = self.t[min(k, self.t.size - 1)] if self.t.size else 0.0
        lines = [f"t = {tt:.2f} s"]
        if self.config != "swing":
            share = 100 * abs(th_mag) / rig3d.QUASI_LINEAR_RAD
            lines.append(f"spring deflection {math.degrees(th_mag):+.1f} deg "
                         f"({share:.0f} % of its 45 deg quasi-linear range)")
        for key, label in (("tau_gen", "generator torque"), ("tau_swing", "swing torque")):
            if key in tau:
                lines.append(f"{label} {tau[key]:+.2f} N m")
        if sig is not None:
            word = "**parts from the model**" if sig > PARTS_AT_SIGMA else "within the noise"
            lines.append(f"ghost: {word} ({sig:.1f} noise sd)")
        self.readout.content = "  \n".join(lines)

    def _loop(self):
        last = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            with self.lock:
                if self.playing and self.t.size > 1:
                    self.time += (now - last) * self.speed
                    if self.time > self.t[-1]:
                        self.time = float(self.t[0])
                k, w = self._index()
                with self.server.atomic():
                    self._pose(k, w)
                    self.handles["meas"][0].visible = (self.angles["meas"] is not None
                                                       and bool(self.ghost_box.value))
                if self.playing:
                    self._pushed.append((now, float(self.time)))
                    self.slider.value = float(self.time)
                self.frames_drawn += 1
            last = now
            self._stop.wait(1.0 / self.fps)

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=2)
        self.server.stop()
