"""Trajectory Tracking Algorithm (Sec. 4.3, Eq. 14–15): the commands to the flight control system."""
import numpy as np

from .angles import wrap_pi


def commands(heading_rad, speed_m_s, psi_tta, v_tta, *, k_psi: float, k_v: float, turn_rate_max_rad_s: float):
    """u_ψ = k_ψ·[ψ^TTA − ψ]_{−π}^{π} saturated at ±ψ̇_max (14); u_V = k_V·(V^TTA − V) (15).

    All arrays (..., N) → u_psi rad/s, u_v m/s².
    """
    u_psi = np.clip(k_psi * wrap_pi(psi_tta - heading_rad), -turn_rate_max_rad_s, turn_rate_max_rad_s)
    return u_psi, k_v * (v_tta - speed_m_s)
