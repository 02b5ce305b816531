"""The closed-loop vehicle of Eq. 1: a unicycle flown by its own flight control system.

    ẋ = V cos ψ,  ẏ = V sin ψ,  V̇ = u_V,  ψ̇ = u_ψ                                   (1)

The same model moves the aircraft of the offline simulator and of ``vehicle_sim``, within the airframe's
``Envelope`` (speed band, turn rate, lateral and longitudinal acceleration).
"""
from typing import NamedTuple

import numpy as np

from .angles import wrap_2pi
from .envelope import Envelope


class State(NamedTuple):
    """Swarm state: position (..., N, 2) in m (ENU), heading ψ (..., N) in rad, speed V (..., N) in m/s."""

    position_m: np.ndarray
    heading_rad: np.ndarray
    speed_m_s: np.ndarray


def step(state: State, u_psi, u_v, dt_s: float, envelope: Envelope) -> State:
    """Advance Eq. 1 by ``dt_s`` with the commands held constant over the step.

    u_psi (..., N) rad/s and u_v (..., N) m/s² are clipped to what the airframe can do: |u_V| ≤ a_lon, the
    speed within [V_min, V_max], then |u_ψ| ≤ min(ψ̇_max, a_lat/V̄) at the step's mean speed V̄; the position
    follows the exact circular arc of the constant turn rate, at the mean of the old and new speed.
    """
    accel = envelope.longitudinal_accel_max_m_s2
    speed = np.clip(state.speed_m_s + np.clip(u_v, -accel, accel) * dt_s, envelope.speed_min_m_s,
                    envelope.speed_max_m_s)
    turn_max = envelope.turn_rate_at(0.5 * (state.speed_m_s + speed))
    turn_rate = np.clip(u_psi, -turn_max, turn_max)
    half_turn = 0.5 * turn_rate * dt_s
    chord = 0.5 * (state.speed_m_s + speed) * dt_s * np.sinc(half_turn / np.pi)
    course = state.heading_rad + half_turn
    position = state.position_m + chord[..., None] * np.stack((np.cos(course), np.sin(course)), axis=-1)
    heading = wrap_2pi(state.heading_rad + 2.0 * half_turn)
    return State(position, heading, speed)
