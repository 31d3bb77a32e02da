"""The 3D view: a viser scene of the swing and the inverted pendulum, animated.

viser runs its own HTTP + websocket server on its own port (the page embeds it in an
iframe). The rig is drawn in the x-z plane (z up), everything rotating about y:

- the swing hangs from the pivot at the origin: an arm to its centre of mass at
  (-L_x, -L_y) in the swing frame and a plate carrying the pin joint at (r_x, -(L_y - r_y));
- the inverted pendulum stands on the pin: a rod to its centre of mass r_2 above the pin
  and a bob there, turned by theta_rel relative to the swing;
- a label shows the time and the spring angle theta_mag = N_2 theta_rel - theta_s.

A scene holds the simulated trajectory (solid) and optionally the measured one (a
translucent ghost), with play, pause, a time slider and a speed control in viser's own
panel; the API can drive the same controls (:meth:`View3D.control`).
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

__all__ = ["View3D"]

_GEOM_DEFAULTS = {"L_y": 0.384, "L_x": 0.029, "r_y": 0.103, "r_x": 0.04, "r_2": 0.095,
                  "N_2": 0.7, "theta_s": 0.0}


def _rot_y(angle: float):
    import viser.transforms as tf

    return tf.SO3.from_y_radians(float(angle)).wxyz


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
        self.server.gui.configure_theme(show_logo=False, show_share_button=False)
        self.host = host
        self.port = int(self.server.get_port())
        self.fps = fps
        # reentrant: setting a GUI value from the animation loop (which holds the lock) can
        # run that value's on_update callback in the same thread, and it takes the lock too
        self.lock = threading.RLock()
        self.t = np.zeros(1)
        self.angles = {"sim": np.zeros((1, 2)), "meas": None}
        self.geom = dict(_GEOM_DEFAULTS)
        self.config = "system"
        self.time = 0.0
        self.playing = False
        self.speed = 1.0
        self.frames_drawn = 0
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
        self.play_btn = gui.add_button("Play / pause")
        self.slider = gui.add_slider("time, s", min=0.0, max=1.0, step=0.01, initial_value=0.0)
        self.speed_in = gui.add_slider("speed", min=0.1, max=10.0, step=0.1, initial_value=1.0)
        self.ghost_box = gui.add_checkbox("show measured (ghost)", True)

        @self.play_btn.on_click
        def _(_evt):
            with self.lock:
                self.playing = not self.playing

        @self.slider.on_update
        def _(_evt):
            with self.lock:
                if not self.playing:
                    self.time = float(self.slider.value)

        @self.speed_in.on_update
        def _(_evt):
            with self.lock:
                self.speed = float(self.speed_in.value)

    def _rig(self, root: str, opacity: float | None, colors):
        sc = self.server.scene
        g = self.geom
        a = g["L_y"] - g["r_y"]
        swing = sc.add_frame(f"{root}/swing", show_axes=False)
        arm_len = math.hypot(g["L_x"], g["L_y"])
        arm_angle = math.atan2(-g["L_x"], -g["L_y"])  # from -z towards -x
        sc.add_box(f"{root}/swing/arm", color=colors[0], dimensions=(0.02, 0.03, arm_len),
                   opacity=opacity, wxyz=_rot_y(arm_angle + math.pi),
                   position=(-g["L_x"] / 2, 0.0, -g["L_y"] / 2))
        sc.add_box(f"{root}/swing/plate", color=colors[0], dimensions=(
            max(0.25, 2 * abs(g["r_x"]) + 0.1), 0.12, 0.015), opacity=opacity,
            position=(0.0, 0.0, -a))
        sc.add_icosphere(f"{root}/swing/com", radius=0.03, color=colors[0], opacity=opacity,
                         position=(-g["L_x"], 0.0, -g["L_y"]))
        pend = sc.add_frame(f"{root}/swing/pendulum", show_axes=False,
                            position=(g["r_x"], 0.0, -a))
        rod = max(2 * g["r_2"], 0.12)
        sc.add_cylinder(f"{root}/swing/pendulum/rod", radius=0.008, height=rod,
                        color=colors[1], opacity=opacity, position=(0.0, 0.0, rod / 2))
        sc.add_icosphere(f"{root}/swing/pendulum/bob", radius=0.035, color=colors[1],
                         opacity=opacity, position=(0.0, 0.0, g["r_2"]))
        return swing, pend

    def _build_scene(self):
        sc = self.server.scene
        sc.reset()
        sc.add_grid("/ground", width=2.0, height=2.0, plane="xy", cell_size=0.1,
                    position=(0.0, 0.0, -0.6))
        sc.add_icosphere("/pivot", radius=0.015, color=(40, 40, 40))
        self.handles = {"sim": self._rig("/rig", None, ((60, 110, 200), (220, 90, 40)))}
        self.handles["meas"] = self._rig("/ghost", 0.3, ((120, 120, 120), (120, 120, 120)))
        self.label = sc.add_label("/info", "t = 0.00 s", position=(0.3, 0.0, 0.35))
        self._pose(0)

    # ---- data --------------------------------------------------------------------------
    def show(self, config: str, t, simulated: dict, measured: dict | None = None,
             params: dict | None = None, title: str = "") -> int:
        """Animate this trajectory (angles in rad); returns the number of frames."""
        t = np.asarray(t, dtype=float)

        def angles(d):
            n = t.size
            sw = np.asarray(d.get("theta_swing", np.zeros(n)), dtype=float)
            rel = np.asarray(d.get("theta_rel", np.zeros(n)), dtype=float)
            if sw.size != n or rel.size != n:
                raise ValueError("every angle series must have as many samples as t")
            return np.stack([sw, rel], axis=1)

        sim = angles(simulated)
        meas = angles(measured) if measured else None
        with self.lock:
            self.t, self.config = t, config
            self.angles = {"sim": sim, "meas": meas}
            self.geom = {**_GEOM_DEFAULTS, **{k: float(v) for k, v in (params or {}).items()
                                               if k in _GEOM_DEFAULTS}}
            self.time = float(t[0]) if t.size else 0.0
            self.playing = True
            self._build_scene()
            self.slider.min = float(t[0]) if t.size else 0.0
            self.slider.max = float(t[-1]) if t.size > 1 else 1.0
            self.title.content = f"**{config}**: {title or 'trajectory'} ({t.size} samples)"
            self.handles["meas"][0].visible = meas is not None
        return int(t.size)

    def control(self, action: str | None = None, time_s: float | None = None,
                speed: float | None = None) -> dict:
        with self.lock:
            if action == "play":
                self.playing = True
            elif action == "pause":
                self.playing = False
            if time_s is not None:
                self.time = float(time_s)
            if speed is not None:
                self.speed = float(speed)
            return {"playing": self.playing, "time": self.time, "speed": self.speed}

    # ---- animation ---------------------------------------------------------------------
    def _pose(self, k: int):
        for key in ("sim", "meas"):
            ang = self.angles.get(key)
            if ang is None or ang.shape[0] == 0:
                continue
            k_ = min(k, ang.shape[0] - 1)
            swing, pend = self.handles[key]
            th_sw = ang[k_, 0] if self.config != "pendulum" else 0.0
            th_rel = ang[k_, 1] if self.config != "swing" else 0.0
            swing.wxyz = _rot_y(-th_sw)
            pend.wxyz = _rot_y(-th_rel)
        ang = self.angles["sim"]
        assert ang is not None  # the simulated trajectory is always there
        k_ = min(k, ang.shape[0] - 1)
        th_mag = self.geom["N_2"] * ang[k_, 1] - self.geom["theta_s"]
        tt = self.t[min(k, self.t.size - 1)] if self.t.size else 0.0
        self.label.text = (f"t = {tt:.2f} s   spring angle {math.degrees(th_mag):+.1f} deg"
                           if self.config != "swing" else f"t = {tt:.2f} s")

    def _loop(self):
        last = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            with self.lock:
                if self.playing and self.t.size > 1:
                    self.time += (now - last) * self.speed
                    if self.time > self.t[-1]:
                        self.time = float(self.t[0])
                k = int(np.searchsorted(self.t, self.time)) if self.t.size else 0
                with self.server.atomic():
                    self._pose(k)
                    self.handles["meas"][0].visible = (self.angles["meas"] is not None
                                                       and bool(self.ghost_box.value))
                if self.playing:
                    self.slider.value = float(self.time)
                self.frames_drawn += 1
            last = now
            self._stop.wait(1.0 / self.fps)

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=2)
        self.server.stop()
