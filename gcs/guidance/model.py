"""The closed-loop vehicle of Eq. 1: a unicycle flown by its own flight control system.

    ẋ = V cos ψ,  ẏ = V sin ψ,  V̇ = u_V,  ψ̇ = u_ψ                                   (1)

The same model moves the aircraft of the offline simulator and of ``vehicle_sim``, within the airframe's
``Envelope`` (speed band, turn rate, lateral and longitudinal acceleration). An autopilot's response lag τ
(``Envelope.response_lag_s``) is flown offline as a dead time on the setpoints (``Delay``).
"""
from typing import NamedTuple

import numpy as np

from .angles import wrap_2pi
from .envelope import Envelope
from .tracking import commands


class State(NamedTuple):
    """Swarm state: position (..., N, 2) in m (ENU), heading ψ (..., N) in rad, speed V (..., N) in m/s."""

    position_m: np.ndarray
    heading_rad: np.ndarray
    speed_m_s: np.ndarray


def step(state: State, u_psi, u_v, dt_s: float, envelope: Envelope) -> State:
    """Advance Eq. 1 by ``dt_s`` with the commands held constant over the step.

    u_psi (..., N) rad/s and u_v (..., N) m/s² are clipped to what the airframe can do: |u_V| ≤ a_lon, the
    speed within [V_min, V_max] (one faster than V_max, a plane out of its take-off climb, slows at no more
    than a_lon: it is not put back in the band at once), then |u_ψ| ≤ min(ψ̇_max, a_lat/V̄) at the step's mean
    speed V̄; the position follows the exact circular arc of the constant turn rate, at the mean of the old and
    new speed.
    """
    accel = envelope.longitudinal_accel_max_m_s2
    speed = np.clip(state.speed_m_s + np.clip(u_v, -accel, accel) * dt_s, envelope.speed_min_m_s,
                    np.maximum(envelope.speed_max_m_s, state.speed_m_s))
    turn_max = envelope.turn_rate_at(0.5 * (state.speed_m_s + speed))
    turn_rate = np.clip(u_psi, -turn_max, turn_max)
    half_turn = 0.5 * turn_rate * dt_s
    chord = 0.5 * (state.speed_m_s + speed) * dt_s * np.sinc(half_turn / np.pi)
    course = state.heading_rad + half_turn
    position = state.position_m + chord[..., None] * np.stack((np.cos(course), np.sin(course)), axis=-1)
    heading = wrap_2pi(state.heading_rad + 2.0 * half_turn)
    return State(position, heading, speed)


def track(state: State, psi_sp, v_sp, dt_s: float, envelope: Envelope, k_psi: float, k_v: float) -> State:
    """One step dt_s toward the setpoints (ψ, V) (..., N): Eq. 14–15's commands, flown by Eq. 1 (``step``)."""
    u_psi, u_v = commands(state.heading_rad, state.speed_m_s, psi_sp, v_sp, k_psi=k_psi, k_v=k_v,
                          turn_rate_max_rad_s=envelope.turn_rate_max_rad_s)
    return step(state, u_psi, u_v, dt_s, envelope)


class Delay:
    """The autopilot's response lag τ as a dead time on the setpoints (ψ, V) (..., N): a setpoint given at t is
    flown from t + τ until the next one takes over, the far-field equivalent of a first-order lag of time
    constant τ (both leave the vehicle τ·ΔV behind an instant answer). Before the first, the vehicles hold the
    heading and speed of ``state``. Times in s on any clock, increasing. Setpoints are kept history_s longer
    than they can be in effect, for ``caught_up``."""

    def __init__(self, state: State, lag_s: float, history_s: float = 0.0):
        self.lag_s, self.history_s = float(lag_s), float(history_s)
        self.times = [-np.inf]
        self.setpoints = [(np.asarray(state.heading_rad, float), np.asarray(state.speed_m_s, float))]

    def give(self, t_s: float, heading_rad, speed_m_s) -> None:
        """The setpoints given at t_s (not before the last given: a clock held back counts as the same time);
        those no longer needed are forgotten."""
        self.times.append(max(t_s, self.times[-1]))
        self.setpoints.append((np.asarray(heading_rad, float), np.asarray(speed_m_s, float)))
        first = self._index(t_s - self.history_s)
        del self.times[:first], self.setpoints[:first]

    def _index(self, t_s: float) -> int:
        """The entry in effect at t_s: the newest given at or before t_s − τ (the oldest kept, if none is)."""
        return max(int(np.searchsorted(self.times, t_s - self.lag_s + 1e-9, side="right")) - 1, 0)

    def given(self):
        """The setpoints (ψ, V) given last."""
        return self.setpoints[-1]

    def in_effect(self, t_s: float):
        """The setpoints (ψ, V) the vehicles fly at t_s."""
        return self.setpoints[self._index(t_s)]

    def slowest(self, begin_s: float, end_s: float):
        """The lowest speed setpoint (N,) in effect at any time from begin_s to end_s (m/s)."""
        return np.min([v for _, v in self.setpoints[self._index(begin_s):self._index(end_s) + 1]], axis=0)

    def ahead(self, state: State, t_s: float, envelope: Envelope, k_psi: float, k_v: float, dt_s: float) -> State:
        """Where the vehicles will be when a setpoint given at t_s takes effect (t_s + τ): ``state`` (at t_s)
        flown through Eq. 14–15 and Eq. 1 on the setpoints in effect meanwhile, in steps of at most dt_s."""
        return self._fly(state, t_s, t_s + self.lag_s, envelope, k_psi, k_v, dt_s)

    def caught_up(self, state: State, t_s: float, lead_s, envelope: Envelope, k_psi: float, k_v: float,
                  dt_s: float) -> State:
        """Each vehicle's ``state`` as of lead_s (N,) before t_s, flown on to t_s through the setpoints in effect
        meanwhile (as ``ahead``): a live sample lead_s old on a link whose uplink delays setpoints, its age plus
        that delay (at most history_s), brought to when a setpoint given at t_s reaches the vehicle."""
        return self._fly(state, t_s - np.asarray(lead_s, dtype=float), t_s, envelope, k_psi, k_v, dt_s)

    def _fly(self, state: State, begin_s, end_s: float, envelope, k_psi, k_v, dt_s) -> State:
        """state flown from begin_s (scalar, or (N,): each vehicle from its own) to end_s; split where a
        setpoint takes over, in steps of at most dt_s (a vehicle starting within a part flies its rest in as
        many, shorter, steps)."""
        begin = np.asarray(begin_s, dtype=float)
        now = float(begin.min())
        marks = sorted({m for m in (t + self.lag_s for t in self.times[1:]) if now + 1e-9 < m < end_s}
                       | {end_s})                                       # 1e-9: as _index counts a take-over
        for mark in marks:
            if mark <= now:
                continue
            psi, v = self.in_effect(now)
            steps = int(np.ceil((mark - now) / dt_s - 1e-9))
            span = mark - now if not begin.ndim else np.clip(mark - np.maximum(begin, now), 0.0, None)
            for _ in range(steps):
                new = track(state, psi, v, span / steps, envelope, k_psi, k_v)
                if begin.ndim:                                          # not started yet: as it is
                    moving = span > 0.0
                    new = State(np.where(moving[..., None], new.position_m, state.position_m),
                                np.where(moving, new.heading_rad, state.heading_rad),
                                np.where(moving, new.speed_m_s, state.speed_m_s))
                state = new
            now = mark
        return state

    def keep(self, rows) -> None:
        """Keep only these rows of the setpoints' first axis (the runs still flying)."""
        self.setpoints = [(psi[rows], v[rows]) for psi, v in self.setpoints]
