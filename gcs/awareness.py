"""Swarm Awareness Algorithm (Sec. 4.1, Eq. 4–5): who each vehicle sees, and its two nearest.

Arrays carry any leading shape (runs); N is the vehicle axis. ``offsets[..., i, j] = P_j − P_i``.
"""
import numpy as np

NONE = -1  # neighbour slot left empty


def visible(offsets, to_target):
    """N*_i of Eq. 5: j is visible to i when |[θ_i,f − θ_ij]_{−π}^{π}| ≤ π/2 (Eq. 4).

    offsets (..., N, N, 2) with offsets[i, j] = P_j − P_i; to_target (..., N, 2) = P^f − P_i.
    The angle test is evaluated as its exact equivalent, LOS_ij · (P^f − P_i) ≥ 0. → bool (..., N, N),
    the diagonal False.
    """
    seen = np.einsum("...ijc,...ic->...ij", offsets, to_target) >= 0.0
    n = offsets.shape[-2]
    return seen & ~np.eye(n, dtype=bool)


def two_nearest(distance_m, allowed):
    """N_i: the two nearest allowed vehicles, nearer first (Sec. 4.1, after Eq. 5).

    distance_m (..., N, N); allowed bool (..., N, N). → indices (..., N, 2) int, NONE where fewer
    than two are allowed.
    """
    n = distance_m.shape[-1]
    d = np.where(allowed, distance_m, np.inf)
    if n < 2:
        return np.full(d.shape[:-1] + (2,), NONE)
    pair = np.argpartition(d, 1, axis=-1)[..., :2]
    pair_d = np.take_along_axis(d, pair, axis=-1)
    order = np.argsort(pair_d, axis=-1, kind="stable")
    pair = np.take_along_axis(pair, order, axis=-1)
    pair_d = np.take_along_axis(pair_d, order, axis=-1)
    return np.where(np.isfinite(pair_d), pair, NONE)
