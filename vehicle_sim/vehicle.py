"""One simulated vehicle: body, battery, autopilot profile, camera, wind and GPS noise.

:meth:`SimVehicle.step` advances everything by one physics tick of simulated time.
The physics frame is NED from the vehicle's start point in the scene (its ground at
power-on); the autopilot's home and EKF origin are points in it (``profiles.base``).
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

import numpy as np

from vehicle_sim.battery import Battery
from vehicle_sim.camera import Camera, Detection
from vehicle_sim.detection import Target
from vehicle_sim.dynamics import KinematicState, Limits, PointMass, Wind
from vehicle_sim.geo import DEFAULT_ORIGIN, GeoOrigin, LocalFrame
from vehicle_sim.profiles import PROFILES, Autopilot
from vehicle_sim.scene import SceneTruth


@dataclass(frozen=True, kw_only=True)
class VehicleConfig:
    sysid: int
    profile: str = "px4"
    geo: GeoOrigin = DEFAULT_ORIGIN
    #: start (home) in the scene frame, ENU metres
    start_xy_m: tuple[float, float] = (0.0, 0.0)
    seed: int = 0
    gps_noise_m: float = 0.0
    wind_ne_mps: tuple[float, float] = (0.0, 0.0)
    gust_sd_mps: float = 0.0
    fov_deg: float = 90.0
    camera_rate_hz: float = 10.0
    #: whether the vehicle carries the simulated camera (it needs a scene too)
    camera: bool = True
    params: dict[str, float] = field(default_factory=dict)
    #: the EKF origin relative to the start point (home at power-on), NED metres: a
    #: negative down component puts the origin above home (``--origin-offset``)
    origin_offset_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: PX4: the ground link's mavlink mode, "normal" or "onboard" (``--mavlink-mode``)
    mavlink_mode: str = "normal"
    #: the camera takes a photo every this many simulated seconds in the air (None: off)
    photo_interval_s: float | None = None
    #: Unix time at simulated time 0 (SYSTEM_TIME); None: the wall clock at creation
    unix_start_s: float | None = None


class SimVehicle:
    def __init__(self, cfg: VehicleConfig, scene: SceneTruth | None = None) -> None:
        self.cfg = cfg
        self.sysid = cfg.sysid
        self.scene = scene
        ground = scene.ground_m(*cfg.start_xy_m) if scene is not None else 0.0
        self.frame = LocalFrame(geo=cfg.geo, home_e_m=cfg.start_xy_m[0],
                                home_n_m=cfg.start_xy_m[1], home_u_m=ground)
        self.body = PointMass(limits=Limits())
        self.battery = Battery()
        profile = PROFILES[cfg.profile]
        self.autopilot: Autopilot = profile(
            body=self.body, battery=self.battery, fence_polygon_ned_m=self._fence_polygon(),
            start_amsl_m=self.frame.home_wgs84[2], origin_ned_m=cfg.origin_offset_ned_m,
            measure=self.measured_pos_ned_m,
        )
        if "MAV_SYSID" in self.autopilot.params.values:
            self.autopilot.params.set("MAV_SYSID", cfg.sysid)
        for name, value in cfg.params.items():
            if not self.autopilot.params.set(name, value):
                raise ValueError(f"parameter {name}={value}: unknown or out of range")
        if cfg.unix_start_s is None:
            from vehicle_sim.clock import unix_time_s

            self.unix_start_s = unix_time_s()
        else:
            self.unix_start_s = cfg.unix_start_s
        self.camera: Camera | None = None
        if scene is not None and cfg.camera:
            self.camera = Camera(targets_xy_m=scene.targets_xy_m, cell_m=scene.cell_m,
                                 fov_deg=cfg.fov_deg, ground_m=scene.ground_m)
        self.wind = Wind(mean_ne_mps=cfg.wind_ne_mps, gust_sd_mps=cfg.gust_sd_mps,
                         seed=cfg.seed * 7919 + cfg.sysid)
        self._gps_rng = random.Random(cfg.seed * 104729 + cfg.sysid)
        self.gps_offset_m = [0.0, 0.0, 0.0]
        self._next_look_s = 0.0
        self.new_detections: list[Detection] = []
        #: camera frames not yet reported: (time, the targets in view)
        self.frames: list[tuple[float, list[Target]]] = []

    def _fence_polygon(self) -> tuple[tuple[float, float], ...] | None:
        s = self.scene
        if s is None:
            return None
        corners = ((0.0, 0.0), (s.width_m, 0.0), (s.width_m, s.height_m), (0.0, s.height_m))
        out = []
        for e, n in corners:
            x, y, _ = self.frame.scene_to_ned(e, n, self.frame.home_u_m)
            out.append((x, y))
        return tuple(out)

    def step(self, t_s: float, dt_s: float) -> None:
        ap = self.autopilot
        self.body.limits = ap.config().limits
        self.battery.drain_scale = ap.params["VSIM_BAT_DRAIN"]
        sp = ap.step(t_s)
        self.body.step(dt_s, sp, armed=ap.armed, wind_ned_mps=self.wind.step(dt_s))
        st = self.body.state()
        self.battery.step(dt_s, armed=ap.armed, airborne=not st.on_ground, speed_mps=st.speed_mps)
        self._gps_step(dt_s)
        if self.camera is not None and t_s >= self._next_look_s:
            self._next_look_s = t_s + 1.0 / self.cfg.camera_rate_hz
            if not st.on_ground:
                e, n, _ = self.frame.ned_to_scene(*st.pos_ned_m)
                self.new_detections.extend(self.camera.look(t_s, e, n, st.alt_m))
                self.frames.append((t_s, list(self.camera.in_view)))
                del self.frames[:-100]

    def _gps_step(self, dt_s: float) -> None:
        """GPS error: a first-order Gauss-Markov process (tau 10 s) of the given sd."""
        sd = self.cfg.gps_noise_m
        if sd <= 0:
            return
        phi = math.exp(-dt_s / 10.0)
        q = sd * math.sqrt(1.0 - phi * phi)
        self.gps_offset_m = [phi * o + q * self._gps_rng.gauss(0.0, 1.0) for o in self.gps_offset_m]

    def state(self) -> KinematicState:
        return self.body.state()

    def measured_pos_ned_m(self) -> tuple[float, float, float]:
        """Position as the autopilot's estimator reports it (true position plus GPS error)."""
        p = self.body.pos
        o = self.gps_offset_m
        return (p[0] + o[0], p[1] + o[1], p[2] + 0.5 * o[2])

    def take_detections(self) -> list[Detection]:
        out, self.new_detections = self.new_detections, []
        return out

    def take_frames(self) -> list[tuple[float, list[Target]]]:
        out, self.frames = self.frames, []
        return out

    def scene_position(self) -> tuple[float, float, float]:
        """The true position in the scene frame (ENU metres)."""
        return self.frame.ned_to_scene(*self.body.pos)


def default_start(scene: SceneTruth | None, index: int) -> tuple[float, float]:
    """The scene's suggested start for the index-th vehicle, else spread along the south edge."""
    if scene is None:
        return (2.0 * index, 0.0)
    if index < len(scene.starts_xy_m):
        x, y = scene.starts_xy_m[index]
        return (float(x), float(y))
    n = index + 1
    x = (index + 0.5) * scene.width_m / max(n, 1)
    return (float(np.clip(x, 0.0, scene.width_m * 0.999)), min(2.0, scene.height_m / 2))
