"""The closed-loop vehicle of Eq. 1: a unicycle flown by its own flight control system.

    ẋ = V cos ψ,  ẏ = V sin ψ,  V̇ = u_V,  ψ̇ = u_ψ                                   (1)

The same model moves the aircraft of the offline simulator and of ``vehicle_sim``.
"""
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .angles import wrap_2pi


@dataclass(frozen=True)
class Limits:
    """What the airframe can do: speed band and turn rate (SI units)."""

    speed_min_m_s: float
    speed_max_m_s: float
    turn_rate_max_rad_s: float


class State(NamedTuple):
    """Swarm state: position (..., N, 2) in m (ENU), heading ψ (..., N) in rad, speed V (..., N) in m/s."""

    position_m: np.ndarray
    heading_rad: np.ndarray
    speed_m_s: np.ndarray


def step(state: State, u_psi, u_v, dt_s: float, limits: Limits) -> State:
    """Advance Eq. 1 by ``dt_s`` with the commands held constant over the step.

    u_psi (..., N) rad/s and u_v (..., N) m/s² are clipped to what the airframe can do (turn rate
    within ±ψ̇_max, speed within [V_min, V_max]); the position follows the exact circular arc of
    the constant turn rate, at the mean of the old and new speed.
    """
    turn_rate = np.clip(u_psi, -limits.turn_rate_max_rad_s, limits.turn_rate_max_rad_s)
    speed = np.clip(state.speed_m_s + u_v * dt_s, limits.speed_min_m_s, limits.speed_max_m_s)
    half_turn = 0.5 * turn_rate * dt_s
    chord = 0.5 * (state.speed_m_s + speed) * dt_s * np.sinc(half_turn / np.pi)
    course = state.heading_rad + half_turn
    position = state.position_m + chord[..., None] * np.stack((np.cos(course), np.sin(course)), axis=-1)
    heading = wrap_2pi(state.heading_rad + 2.0 * half_turn)
    return State(position, heading, speed)
