"""Triangular Formation Algorithm (Sec. 3, Alg. 1, Eq. 2–3).

Every function is vectorised: positions are (..., 2) arrays, any leading shape (vehicles, runs).
"""
import numpy as np

from .angles import bearing, norm, wrap_2pi


def fictitious_point(p_i, p_j, psi_i):
    """The second point for a vehicle with one neighbour (Sec. 3, unnumbered equation).

    P_k = [x_i − |P_i − P_j| sin ψ_i,  y_i + |P_i − P_j| cos ψ_i]: at the neighbour's distance, to the
    left of the current heading. p_i, p_j (..., 2); psi_i (...) → (..., 2).
    """
    d_ij = norm(p_i - p_j)
    return p_i + d_ij[..., None] * np.stack((-np.sin(psi_i), np.cos(psi_i)), axis=-1)


def desired_position(p_i, p_j, p_k, d_bar_m: float, fictitious=None):
    """P̂_i of Alg. 1: apex of the isosceles triangle on P_jP_k with legs d̄, on P_i's side (Eq. 2);
    the centroid of P_iP_jP_k when any edge is longer than 2d̄ (Eq. 3).

    fictitious (...) bool, optional (a named departure, ``single_neighbour_midpoint``): where P_k is the
    fictitious point of a vehicle with one neighbour, Eq. 3 gathers the vehicles only: the midpoint of P_i and
    P_j. The fictitious point turns with ψ_i, so its centroid P_i + |P_i − P_j|(u_ij + l_i)/3 (l_i: left of
    the heading) is P_i itself whenever P_j lies abeam on the right: a follower far from its one neighbour
    flies round it at whatever range it has.

    p_i, p_j, p_k (..., 2) → (..., 2). Δθ = [θ_jk − θ_i,M]₀^{2π} in [0, π) puts the apex at
    (x_M − h sin θ_jk, y_M + h cos θ_jk), otherwise at (x_M + h sin θ_jk, y_M − h cos θ_jk).
    """
    edge_max = np.maximum(np.maximum(norm(p_j - p_k), norm(p_i - p_k)), norm(p_i - p_j))
    centroid = (p_i + p_j + p_k) / 3.0                                       # Eq. 3
    if fictitious is not None:
        centroid = np.where(np.asarray(fictitious)[..., None], 0.5 * (p_i + p_j), centroid)
    p_m = 0.5 * (p_j + p_k)
    theta_jk = bearing(p_k, p_j)
    theta_im = bearing(p_i, p_m)
    delta = wrap_2pi(theta_jk - theta_im)
    half_base_sq = 0.25 * ((p_j - p_k) ** 2).sum(axis=-1)
    h = np.sqrt(np.maximum(d_bar_m ** 2 - half_base_sq, 0.0))
    side = np.where(delta < np.pi, 1.0, -1.0)                                 # Eq. 2, two cases
    apex = p_m + (side * h)[..., None] * np.stack((-np.sin(theta_jk), np.cos(theta_jk)), axis=-1)
    return np.where((edge_max > 2.0 * d_bar_m)[..., None], centroid, apex)
