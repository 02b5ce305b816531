"""Swarm Control Algorithm (Sec. 4.2, Eq. 6–9) and the three schemes of Sec. 5.

Shapes: positions (..., N, 2), per-vehicle values (..., N); the target P^f is (..., 2) or (..., N, 2).
"""
from enum import Enum

import numpy as np

from .angles import norm, unit, wrap_2pi, wrap_pi


class Scheme(str, Enum):
    """The SCA architectures of Sec. 5."""

    FIXED_LEADER = "fixed-leader"   # Sec. 5.1: preassigned graph, vehicle 1 leads
    FREE_LEADER = "free-leader"     # Sec. 5.2: SAA every step, |N_i| = 0 makes a leader
    NO_LEADER = "no-leader"         # Sec. 5.3: everyone blends formation and target


def gains(scheme: Scheme, has_neighbors, k_tfa: float, k_target: float):
    """(k_TFA, k_Target) of Eq. 6 per vehicle as Sec. 5 sets them. has_neighbors (..., N) → two (..., N).

    Leader–follower schemes (5.1, 5.2): a leader (no neighbours) has k_TFA = 0, k_Target ≠ 0; a
    follower has k_TFA ≠ 0, k_Target = 0. No leader (5.3): both non-zero for every vehicle.
    """
    if scheme is Scheme.NO_LEADER:
        ones = np.ones(np.shape(has_neighbors))
        return k_tfa * ones, k_target * ones
    return np.where(has_neighbors, k_tfa, 0.0), np.where(has_neighbors, 0.0, k_target)


def reference(position_m, heading_rad, desired_m, has_neighbors, to_target_m, target_bearing, k_tfa, k_target,
              *, speed_ref_m_s: float, speed_min_m_s: float, speed_max_m_s: float, dt_s: float):
    """Reference heading ψ̃ and speed Ṽ of the SCA (Eq. 6–9). → psi_ref (..., N) in [0, 2π), v_ref (..., N).

    to_target_m (..., N, 2) = P^f − P_i and target_bearing (..., N) = θ_i,f are shared with the CAA.
    Γ_i = k_TFA·(P̂_i − P_i)/|P̂_i − P_i| + k_Target·(P^f − P_i)/|P^f − P_i|               (6)
    P̂_i counts as inside the half-plane T_i when |ψ̂_i − ψ_i| ≤ π/2, ψ̂_i the bearing to P̂_i (7);
    ψ̃_i = ∠Γ_i if N_i ≠ ∅ and P̂_i ∈ T_i, else the bearing to P^f                             (8)
    Ṽ_i = V_r if N_i = ∅; |P̂_i − P_i|/(2Δt) if P̂_i ∈ T_i; V_min otherwise; within [V_min, V_max] (9)
    A desired point on the vehicle itself counts as ahead; a zero Γ keeps the current heading.
    """
    to_desired = desired_m - position_m
    gap_m = norm(to_desired)
    psi_hat = np.arctan2(to_desired[..., 1], to_desired[..., 0])
    ahead = (np.abs(wrap_pi(psi_hat - heading_rad)) <= 0.5 * np.pi) | (gap_m == 0.0)        # Eq. 7
    gamma = k_tfa[..., None] * unit(to_desired) + k_target[..., None] * unit(to_target_m)  # Eq. 6
    gamma_bearing = np.where((gamma[..., 0] != 0.0) | (gamma[..., 1] != 0.0),
                             wrap_2pi(np.arctan2(gamma[..., 1], gamma[..., 0])), heading_rad)
    follow = has_neighbors & ahead
    psi_ref = np.where(follow, gamma_bearing, target_bearing)                              # Eq. 8
    v_ref = np.where(~has_neighbors, speed_ref_m_s,
                     np.where(ahead, gap_m / (2.0 * dt_s), speed_min_m_s))                 # Eq. 9
    return psi_ref, np.clip(v_ref, speed_min_m_s, speed_max_m_s)
