"""Collision Avoidance Algorithm (Sec. 4.3, Eq. 10–13): fixed circular obstacles and the other vehicles.

Shapes: positions (..., N, 2), per-vehicle values (..., N), obstacles (M, 2) and (M,), or (..., M, 2) and
(..., M) with the runs' leading axes when runs flown side by side have different obstacles.
"""
from typing import NamedTuple

import numpy as np

from . import awareness
from .angles import bearing, norm, wrap_2pi, wrap_pi
from .neighbourhood import Neighbours


class Threat(NamedTuple):
    """The nearest colliding obstacle C_j* of each vehicle (Eq. 10–11)."""

    active: np.ndarray        # (..., N) bool: some obstacle or vehicle is colliding
    center_m: np.ndarray      # (..., N, 2) its centre
    clearance_m: np.ndarray   # (..., N) |P_i − C_j*| − R_j*
    is_vehicle: np.ndarray    # (..., N) bool: C_j* is another vehicle (Ō_i), not a fixed obstacle (O_i)


def nearest_threat(position_m, to_target_m, near: Neighbours, obstacle_center_m, obstacle_radius_m,
                   vehicle_radius_m, d_safety_m: float, *, all_around: bool = False,
                   velocity_m_s=None) -> Threat:
    """O_i (Eq. 10): fixed obstacles with centre in T_i (the half-plane toward P^f) and
    |P_i − C_j| − R_j ≤ d_safety; Ō_i (Eq. 11): vehicles with |P_i − P_j| − R̄_j ≤ d_safety, in any
    direction. The nearest of both (by clearance) is the one acted on.

    Options (off = as the paper writes it): ``all_around`` drops the half-plane test of Eq. 10;
    ``velocity_m_s`` (..., N, 2), when given, keeps in Ō_i only the vehicles whose range to i is
    shrinking, so a vehicle already moving apart cannot mask one closing in.

    to_target_m (..., N, 2) = P^f − P_i; near: each vehicle's candidate neighbours (every vehicle
    within R̄ + d_safety among them); vehicle_radius_m R̄_j (..., N); obstacles (M, 2), (M,) shared by every
    run, or (..., M, 2), (..., M) per run (pad with centres far away, radius 0: never a threat).
    """
    obstacle_offset = obstacle_center_m[..., None, :, :] - position_m[..., :, None, :]  # (..., N, M, 2)
    obstacle_clear = norm(obstacle_offset) - obstacle_radius_m[..., None, :]
    in_half_plane = all_around | ((obstacle_offset[..., 0] * to_target_m[..., None, 0]
                                   + obstacle_offset[..., 1] * to_target_m[..., None, 1]) >= 0.0)
    obstacle_clear = np.where(in_half_plane & (obstacle_clear <= d_safety_m), obstacle_clear, np.inf)

    vehicle_clear = near.distance_m - awareness.gather(vehicle_radius_m, near.index)  # (..., N, K)
    ignore = vehicle_clear > d_safety_m
    if velocity_m_s is not None:
        closing = awareness.gather(velocity_m_s, near.index) - velocity_m_s[..., :, None, :]
        offset = near.offset_m
        ignore |= offset[..., 0] * closing[..., 0] + offset[..., 1] * closing[..., 1] >= 0.0   # d|P_j − P_i|/dt ≥ 0
    vehicle_clear = np.where(ignore, np.inf, vehicle_clear)

    clear = np.concatenate((obstacle_clear, vehicle_clear), axis=-1)                  # (..., N, M + K)
    nearest = np.argmin(clear, axis=-1)
    clearance = awareness.take(clear, nearest[..., None])[..., 0]
    m = obstacle_center_m.shape[-2]
    is_vehicle = nearest >= m
    slot = np.maximum(nearest - m, 0)[..., None]
    center = position_m + np.stack((awareness.take(near.offset_m[..., 0], slot)[..., 0],
                                    awareness.take(near.offset_m[..., 1], slot)[..., 0]), axis=-1)
    if m:
        j = np.minimum(nearest, m - 1)
        obstacle = (obstacle_center_m[j] if obstacle_center_m.ndim == 2 else                # (..., N, 2)
                    np.take_along_axis(obstacle_center_m, j[..., None], axis=-2))
        center = np.where(is_vehicle[..., None], center, obstacle)
    return Threat(np.isfinite(clearance), center, np.where(np.isfinite(clearance), clearance, 0.0), is_vehicle)


def avoid(position_m, heading_rad, psi_ref, v_ref, target_bearing, threat: Threat, *,
          d_safety_m: float, speed_min_m_s: float, speed_max_m_s: float, obstacle_slowdown: bool = False):
    """Tracking references ψ^TTA, V^TTA (Eq. 12–13). → two (..., N).

    With θ_j*i the bearing from C_j* to P_i and α¹,² = θ_j*i ± (π/2)·(|P_i − C_j*| − R_j*)/d_safety:
    ψ^TTA = ψ̃ if |ψ̃ − θ_j*i| < π/2, else the one of {θ_j*i, α¹, α²} closest to θ_i,f      (12)
    V^TTA = Ṽ for a fixed obstacle; for a vehicle V_min if |ψ^TTA − ψ| > π/2, else V_max      (13)
    Without a threat, ψ^TTA = ψ̃ and V^TTA = Ṽ. Option ``obstacle_slowdown`` (off = as written): a
    fixed obstacle also gets V_min when |ψ^TTA − ψ| > π/2, so the turn fits inside d_safety.
    """
    theta = bearing(threat.center_m, position_m)
    spread = 0.5 * np.pi * threat.clearance_m / d_safety_m
    candidates = wrap_2pi(np.stack((theta, theta + spread, theta - spread), axis=-1))
    best = np.argmin(np.abs(wrap_pi(candidates - target_bearing[..., None])), axis=-1)
    escape = awareness.take(candidates, best[..., None])[..., 0]
    keep = ~threat.active | (np.abs(wrap_pi(psi_ref - theta)) < 0.5 * np.pi)
    psi_tta = np.where(keep, psi_ref, escape)                                              # Eq. 12
    turn_back = np.abs(wrap_pi(psi_tta - heading_rad)) > 0.5 * np.pi
    v_vehicle = np.where(turn_back, speed_min_m_s, speed_max_m_s)
    v_obstacle = np.where(turn_back, speed_min_m_s, v_ref) if obstacle_slowdown else v_ref
    v_tta = np.where(threat.active, np.where(threat.is_vehicle, v_vehicle, v_obstacle), v_ref)  # Eq. 13
    return psi_tta, v_tta
