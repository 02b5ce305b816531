"""What the vehicles' sensors report: the true state through the autopilot's geodesy, GPS noise and any
glitch's offset on top, computed for all vehicles at once and cached per physics step."""
import math

import numpy as np

from gcs import geodesy

from .telemetry import Kinematics, roll_for_turn


class Sensors:
    def __init__(self, swarm, origin, projection: str, gps_noise_m: float, rng: np.random.Generator,
                 ekf_origin_m):
        self.swarm, self.origin = swarm, origin
        self.to_ne, self.to_latlon = geodesy.PROJECTIONS[projection]
        self.gps_noise_m, self.rng = gps_noise_m, rng
        self.ekf_origin_m = np.array(ekf_origin_m, dtype=float)   # (N, 2) ENU where each vehicle booted
        self.glitch_m = np.zeros_like(self.ekf_origin_m)          # (N, 2) ENU offset of a GPS glitch
        self._t_s = None

    def set_glitch(self, i: int, offset_m) -> None:
        self.glitch_m[i] = offset_m
        self._t_s = None

    def latlon(self, position_enu_m):
        """(lat, lon) degrees of ENU positions (..., 2)."""
        p = np.asarray(position_enu_m, dtype=float)
        return self.to_latlon(self.origin.lat_deg, self.origin.lon_deg, p[..., 1], p[..., 0])

    def enu(self, lat_deg, lon_deg):
        north, east = self.to_ne(lat_deg, lon_deg, self.origin.lat_deg, self.origin.lon_deg)
        return np.stack((east, north), axis=-1)

    def _refresh(self):
        s = self.swarm
        if self._t_s == s.t_s:
            return
        self._t_s = s.t_s
        p = s.position_m
        if self.gps_noise_m > 0:
            p = p + self.rng.normal(0.0, self.gps_noise_m, p.shape)
        p = p + self.glitch_m
        self.lat, self.lon = self.latlon(p)
        self.local = p - self.ekf_origin_m
        self.velocity = s.ground_velocity_m_s()

    def kinematics(self, i: int) -> Kinematics:
        self._refresh()
        s = self.swarm
        yaw = math.remainder(0.5 * math.pi - float(s.heading_rad[i]), 2 * math.pi)
        speed = float(s.speed_m_s[i])
        return Kinematics(float(self.lat[i]), float(self.lon[i]), float(s.alt_m[i]), float(self.local[i, 1]),
                          float(self.local[i, 0]), float(self.velocity[i, 1]), float(self.velocity[i, 0]),
                          -float(s.climb_m_s[i]), yaw, roll_for_turn(speed, float(s.turn_rate_rad_s[i])),
                          -float(s.turn_rate_rad_s[i]), speed / s.loop.eas2tas)
