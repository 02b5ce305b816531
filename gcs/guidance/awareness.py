"""Swarm Awareness Algorithm (Sec. 4.1, Eq. 4–5): who each vehicle sees, and its two nearest.

Arrays carry any leading shape (runs); N is the vehicle axis. ``offsets[..., i, j] = P_j − P_i``.
"""
import numpy as np

NONE = -1  # neighbour slot left empty


def visible(offsets, to_target):
    """N*_i of Eq. 5: j is visible to i when |[θ_i,f − θ_ij]_{−π}^{π}| ≤ π/2 (Eq. 4).

    offsets (..., N, K, 2) with offsets[i, k] = P_j − P_i for i's k-th candidate j; to_target (..., N, 2)
    = P^f − P_i. The angle test is evaluated as its exact equivalent, LOS_ij · (P^f − P_i) ≥ 0.
    → bool (..., N, K). (A vehicle's own row entry is excluded by its infinite distance, not here.)
    """
    return (offsets[..., 0] * to_target[..., :, None, 0] + offsets[..., 1] * to_target[..., :, None, 1]) >= 0.0


def take(values, index):
    """values (..., M) indexed along the last axis by index (..., K) of the same leading shape → (..., K)."""
    flat = values.reshape(-1, values.shape[-1])
    rows = np.arange(flat.shape[0])[:, None]
    return flat[rows, index.reshape(flat.shape[0], -1)].reshape(index.shape)


def gather(values, index):
    """Per-vehicle values (..., N, *rest) picked by vehicle index (..., N, K) → (..., N, K, *rest);
    NONE slots give vehicle 0's value."""
    lead = index.shape[:-2]
    n = values.shape[len(lead)]
    rest = values.shape[len(lead) + 1:]
    flat = values.reshape((-1,) + rest)                                  # (runs × N, *rest)
    picked = np.maximum(index, 0).reshape(-1, index.shape[-2] * index.shape[-1])
    if picked.shape[0] > 1:
        picked = picked + np.arange(0, picked.shape[0] * n, n)[:, None]  # run r starts at r·N
    return np.take(flat, picked, axis=0).reshape(index.shape + rest)


def two_nearest(distance_m, allowed):
    """N_i: the two nearest allowed vehicles, nearer first (Sec. 4.1, after Eq. 5).

    distance_m (..., N, K) to each candidate (+inf excludes it); allowed bool (..., N, K). → candidate
    slots (..., N, 2) int, NONE where fewer than two are allowed.
    """
    n = distance_m.shape[-1]
    if n < 2:
        return np.full(distance_m.shape[:-1] + (2,), NONE)
    d = np.where(allowed, distance_m, np.inf)
    pair = np.argpartition(d, 1, axis=-1)[..., :2]
    pair_d = take(d, pair)
    swap = pair_d[..., 1] < pair_d[..., 0]
    pair = np.where(swap[..., None], pair[..., ::-1], pair)
    pair_d = np.where(swap[..., None], pair_d[..., ::-1], pair_d)
    return np.where(np.isfinite(pair_d), pair, NONE)
