"""What an airframe can do, as one value: speed band, turn rate and acceleration limits (SI units).

The paper's Eq. 1 vehicle is limited only by its speed band [V_min, V_max] and turn rate ψ̇_max (Table 1). A
real airframe is also limited by its accelerations: a lateral limit a_lat bounds the turn rate at speed V to

    ψ̇ ≤ min(ψ̇_max, a_lat / V)                 (a multirotor at 10 m/s with 2.5 m/s² turns at 14 °/s, not 60)

and a longitudinal limit a_lon bounds |V̇|. V_min may be 0 for an aircraft that can hover and must be > 0 for a
fixed wing. The same value moves the offline vehicle (``model.step``) and bounds what the safety filter
(``safety``) assumes, so the vehicle can do no more than the filter plans with; ``tighter`` intersects the
scenario's envelope with the one an autopilot reports, to fly within both.

A real autopilot also answers late: ``response_lag_s`` τ is the time from a new setpoint until the vehicle
follows it at full authority (ArduCopter: WPNAV_ACCEL/PSC_JERK_XY + 1/PSC_VELXY_P; the autopilots' ``envelope``
say how each is read). The offline vehicle flies it as a dead time on the setpoints (``model.Delay``), the far-field
equivalent of a first-order lag of time constant τ, and the safety filter plans from where the vehicle will be
when its command takes effect (``safety``).
"""
import dataclasses
import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Envelope:
    """Speed band (m/s), turn-rate limit (rad/s) and acceleration limits (m/s², +inf: none). A field may be a
    per-vehicle array (..., N) where vehicles differ (``vehicle_sim``: V_min 0 on the ground)."""

    speed_min_m_s: float
    speed_max_m_s: float
    turn_rate_max_rad_s: float
    lateral_accel_max_m_s2: float = math.inf
    longitudinal_accel_max_m_s2: float = math.inf
    response_lag_s: float = 0.0

    def __post_init__(self):
        if not np.all((0.0 <= np.asarray(self.speed_min_m_s)) & (self.speed_min_m_s <= np.asarray(self.speed_max_m_s))):
            raise ValueError(f"speed band [{self.speed_min_m_s}, {self.speed_max_m_s}] m/s is empty or negative")
        if not all(np.all(np.asarray(x) > 0) for x in (self.turn_rate_max_rad_s, self.lateral_accel_max_m_s2,
                                                         self.longitudinal_accel_max_m_s2)):
            raise ValueError("turn rate and acceleration limits must be > 0")
        if not np.all(np.asarray(self.response_lag_s) >= 0):
            raise ValueError(f"response lag {self.response_lag_s} s is negative")

    def turn_rate_at(self, speed_m_s):
        """ψ̇ limit (rad/s) at speed V (m/s, any shape): min(ψ̇_max, a_lat/V); ψ̇_max at V = 0."""
        v = np.asarray(speed_m_s, dtype=float)
        with np.errstate(divide="ignore"):
            return np.minimum(self.turn_rate_max_rad_s, self.lateral_accel_max_m_s2 / v)

    def turn_radius_m(self, speed_m_s):
        """The tightest turn's radius V / ψ̇(V) in m at speed V (m/s)."""
        return np.asarray(speed_m_s, dtype=float) / self.turn_rate_at(speed_m_s)

    def max_accel_m_s2(self):
        """The largest acceleration the envelope allows (m/s²): its lateral or longitudinal limit, or the turn
        rate's centripetal ψ̇_max·V_max where both are unlimited."""
        return np.maximum(np.minimum(self.lateral_accel_max_m_s2, self.turn_rate_max_rad_s * self.speed_max_m_s),
                          np.where(np.isinf(self.longitudinal_accel_max_m_s2), 0.0, self.longitudinal_accel_max_m_s2))

    def tighter(self, other: "Envelope") -> "Envelope":
        """What both envelopes allow: the narrower speed band, the smaller of each limit and the longer response
        lag. Raises ValueError when the speed bands do not overlap (no speed both allow)."""
        limits = dataclasses.fields(self)[1:-1]
        return Envelope(np.maximum(self.speed_min_m_s, other.speed_min_m_s),
                        *(np.minimum(getattr(self, f.name), getattr(other, f.name)) for f in limits),
                        np.maximum(self.response_lag_s, other.response_lag_s))

    def as_dict(self) -> dict:
        """A scalar envelope as metrics.json shows it: SI values by name, the turn rate in °/s, None where unlimited."""
        def value(x):
            return None if math.isinf(x) else round(float(x), 6)
        return {"speed_min_m_s": value(self.speed_min_m_s), "speed_max_m_s": value(self.speed_max_m_s),
                "turn_rate_max_deg_s": value(math.degrees(self.turn_rate_max_rad_s)),
                "lateral_accel_max_m_s2": value(self.lateral_accel_max_m_s2),
                "longitudinal_accel_max_m_s2": value(self.longitudinal_accel_max_m_s2),
                "response_lag_s": value(self.response_lag_s)}

    @classmethod
    def from_dict(cls, d: dict) -> "Envelope":
        """The inverse of ``as_dict``."""
        def limit(x):
            return math.inf if x is None else float(x)
        return cls(float(d["speed_min_m_s"]), limit(d["speed_max_m_s"]), math.radians(limit(d["turn_rate_max_deg_s"])),
                   limit(d["lateral_accel_max_m_s2"]), limit(d["longitudinal_accel_max_m_s2"]),
                   float(d.get("response_lag_s") or 0.0))

    def __str__(self) -> str:
        return (f"{self.speed_min_m_s:g}-{self.speed_max_m_s:g} m/s, turn {math.degrees(self.turn_rate_max_rad_s):g} °/s, "
                f"a_lat {self.lateral_accel_max_m_s2:.3g} m/s², a_lon {self.longitudinal_accel_max_m_s2:.3g} m/s², lag {self.response_lag_s:.3g} s")
