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
    # the other fixed obstacles too close to a fixed C_j* to pass between, colliding or not (``nearest_threat``'s
    # option ``pair_gap_m``), per obstacle (..., N, M), or (..., N, 0) without the option:
    pair_theta_rad: np.ndarray    # the bearing θ_bi from each to P_i; NaN where not such an obstacle
    pair_clearance_m: np.ndarray  # its |P_i − C_b| − R_b


def nearest_threat(position_m, to_target_m, near: Neighbours, obstacle_center_m, obstacle_radius_m,
                   vehicle_radius_m, d_safety_m: float, *, all_around: bool = False,
                   velocity_m_s=None, pair_gap_m: float | None = None) -> Threat:
    """O_i (Eq. 10): fixed obstacles with centre in T_i (the half-plane toward P^f) and
    |P_i − C_j| − R_j ≤ d_safety; Ō_i (Eq. 11): vehicles with |P_i − P_j| − R̄_j ≤ d_safety, in any
    direction. The nearest of both (by clearance) is the one acted on.

    Options (off = as the paper writes it): ``all_around`` drops the half-plane test of Eq. 10;
    ``velocity_m_s`` (..., N, 2), when given, keeps in Ō_i only the vehicles whose range to i is
    shrinking, so a vehicle already moving apart cannot mask one closing in; ``pair_gap_m``, when given and
    C_j* is a fixed obstacle: the other fixed obstacles less than pair_gap_m from it, edge to edge (too close
    to pass between), are reported too, colliding or not, for ``avoid`` to act on them together.

    to_target_m (..., N, 2) = P^f − P_i; near: each vehicle's candidate neighbours (every vehicle
    within R̄ + d_safety among them); vehicle_radius_m R̄_j (..., N); obstacles (M, 2), (M,) shared by every
    run, or (..., M, 2), (..., M) per run (pad with centres far away, radius 0: never a threat).
    """
    obstacle_offset = obstacle_center_m[..., None, :, :] - position_m[..., :, None, :]  # (..., N, M, 2)
    obstacle_clear = edge_clear = norm(obstacle_offset) - obstacle_radius_m[..., None, :]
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
    pair_theta, pair_clear = np.zeros(clearance.shape + (0,)), np.zeros(clearance.shape + (0,))
    if m:
        j = np.minimum(nearest, m - 1)
        center = np.where(is_vehicle[..., None], center, _obstacle_center(obstacle_center_m, j))
        if pair_gap_m is not None:
            close = _gaps(obstacle_center_m, obstacle_radius_m) < pair_gap_m                   # (..., M, M)
            close = close[j] if close.ndim == 2 else np.take_along_axis(close, j[..., None], axis=-2)
            paired = close & (np.isfinite(clearance) & ~is_vehicle)[..., None]                # (..., N, M)
            pair_theta, pair_clear = np.full(paired.shape, np.nan), np.zeros(paired.shape)
            rows = np.nonzero(paired.any(axis=-1))
            if rows[0].size:
                off = obstacle_offset[rows]                                                   # (R, M, 2)
                pair_theta[rows] = np.where(paired[rows], wrap_2pi(np.arctan2(-off[..., 1], -off[..., 0])), np.nan)
                pair_clear[rows] = np.where(paired[rows], edge_clear[rows], 0.0)
    return Threat(np.isfinite(clearance), center, np.where(np.isfinite(clearance), clearance, 0.0), is_vehicle,
                  pair_theta, pair_clear)


def _gaps(obstacle_center_m, obstacle_radius_m):
    """Edge-to-edge distance between every two obstacles (..., M, M); inf from one to itself."""
    gap = (norm(obstacle_center_m[..., :, None, :] - obstacle_center_m[..., None, :, :])
           - obstacle_radius_m[..., :, None] - obstacle_radius_m[..., None, :])
    return np.where(np.eye(gap.shape[-1], dtype=bool), np.inf, gap)


def _obstacle_center(obstacle_center_m, j):
    """Centres of obstacles j (..., N) from (M, 2) or (..., M, 2) → (..., N, 2)."""
    return (obstacle_center_m[j] if obstacle_center_m.ndim == 2 else
            np.take_along_axis(obstacle_center_m, j[..., None], axis=-2))


def avoid(position_m, heading_rad, psi_ref, v_ref, target_bearing, threat: Threat, *,
          d_safety_m: float, speed_min_m_s: float, speed_max_m_s: float, obstacle_slowdown: bool = False):
    """Tracking references ψ^TTA, V^TTA (Eq. 12–13). → two (..., N).

    With θ_j*i the bearing from C_j* to P_i and α¹,² = θ_j*i ± (π/2)·(|P_i − C_j*| − R_j*)/d_safety:
    ψ^TTA = ψ̃ if |ψ̃ − θ_j*i| < π/2, else the one of {θ_j*i, α¹, α²} closest to θ_i,f      (12)
    V^TTA = Ṽ for a fixed obstacle; for a vehicle V_min if |ψ^TTA − ψ| > π/2, else V_max      (13)
    Without a threat, ψ^TTA = ψ̃ and V^TTA = Ṽ. Option ``obstacle_slowdown`` (off = as written): a
    fixed obstacle also gets V_min when |ψ^TTA − ψ| > π/2, so the turn fits inside d_safety.
    Where the threat reports fixed obstacles too close to C_j* to pass between (``nearest_threat``'s
    ``pair_gap_m``; off = as written), Eq. 12 acts on them and C_j* at once: ψ̃ is kept only if it heads away
    from every one (|ψ̃ − θ| < π/2 each), and the escape is the candidate of any (each its own {θ, α¹, α²},
    α¹,² the tangents θ ± π/2 for one beyond d_safety) closest to θ_i,f among those heading away from every one;
    the paper's choice when none does (obstacles facing each other across the vehicle). A single nearest
    threat flip-flops in the pocket that touching obstacles make, each escape heading into the other; and
    counting the neighbour only once it collides too picks the side through the closed gap while it does not
    and the other side once it does, a livelock at the gap.
    """
    theta = bearing(threat.center_m, position_m)
    candidates = _escapes(theta, threat.clearance_m, d_safety_m)
    best = np.argmin(np.abs(wrap_pi(candidates - target_bearing[..., None])), axis=-1)
    escape = awareness.take(candidates, best[..., None])[..., 0]
    keep = ~threat.active | _away(psi_ref, theta)
    rows = np.nonzero(np.isfinite(threat.pair_theta_rad).any(axis=-1))
    if rows[0].size:                                       # the vehicles between touching obstacles
        thetas = np.concatenate((theta[rows][:, None], threat.pair_theta_rad[rows]), axis=-1)      # (R, 1 + M)
        others = _escapes(threat.pair_theta_rad[rows], threat.pair_clearance_m[rows], d_safety_m)  # (R, M, 3)
        joint = np.concatenate((candidates[rows], others.reshape(len(others), -1)), axis=-1)       # (R, 3 + 3M)
        ok = np.isfinite(joint) & _away_from_all(joint, thetas)
        miss = np.where(ok, np.abs(wrap_pi(joint - target_bearing[rows][:, None])), np.inf)
        pick = awareness.take(joint, np.argmin(miss, axis=-1)[:, None])[:, 0]
        escape[rows] = np.where(ok.any(axis=-1), pick, escape[rows])
        keep[rows] &= _away_from_all(psi_ref[rows][:, None], thetas)[:, 0]
    psi_tta = np.where(keep, psi_ref, escape)                                              # Eq. 12
    turn_back = np.abs(wrap_pi(psi_tta - heading_rad)) > 0.5 * np.pi
    v_vehicle = np.where(turn_back, speed_min_m_s, speed_max_m_s)
    v_obstacle = np.where(turn_back, speed_min_m_s, v_ref) if obstacle_slowdown else v_ref
    v_tta = np.where(threat.active, np.where(threat.is_vehicle, v_vehicle, v_obstacle), v_ref)  # Eq. 13
    return psi_tta, v_tta


def _escapes(theta, clearance_m, d_safety_m):
    """Eq. 12's candidates {θ, α¹, α²} (..., N, 3); beyond d_safety (an obstacle acted on with C_j*, not itself
    colliding) α¹,² are the tangents θ ± π/2, not angles that wrap round."""
    spread = 0.5 * np.pi * np.minimum(clearance_m, d_safety_m) / d_safety_m
    return wrap_2pi(np.stack((theta, theta + spread, theta - spread), axis=-1))


def _away(heading, theta):
    """The heading points away from the obstacle whose bearing to the vehicle is theta: |ψ − θ| < π/2."""
    return np.abs(wrap_pi(heading - theta)) < 0.5 * np.pi


def _away_from_all(heading, thetas):
    """Each of headings (R, C) points away from every obstacle of thetas (R, T) (NaN: none) → (R, C)."""
    return (_away(heading[:, :, None], thetas[:, None, :]) | np.isnan(thetas)[:, None, :]).all(axis=-1)
