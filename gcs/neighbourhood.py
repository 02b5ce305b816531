"""Which vehicles each vehicle looks at: every other one in a small swarm, the nearest few in a large one.

The guidance only ever needs, per vehicle, its nearest neighbours (the two of the SAA) and the vehicles
close enough to collide (Eq. 11). Up to ``ALL_PAIRS_MAX`` vehicles every pair is kept; beyond, a k-d
tree gives each vehicle its k nearest, widened until every vehicle within ``radius_m`` is included, so
a step costs O(N log N) instead of O(N²). Rows are exact: nothing within the radius is ever dropped.
"""
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

ALL_PAIRS_MAX = 64
NEAREST_K = 12


class Neighbours(NamedTuple):
    """Candidate j for each vehicle i: index (..., N, K), offset P_j − P_i (..., N, K, 2), distance
    (..., N, K) with +inf for i itself; ``complete`` is True when every row holds all N vehicles."""

    index: np.ndarray
    offset_m: np.ndarray
    distance_m: np.ndarray
    complete: bool


def all_pairs(position_m) -> Neighbours:
    n = position_m.shape[-2]
    offset = position_m[..., None, :, :] - position_m[..., :, None, :]
    distance = np.hypot(offset[..., 0], offset[..., 1])
    distance[..., np.arange(n), np.arange(n)] = np.inf
    return Neighbours(np.broadcast_to(np.arange(n), distance.shape), offset, distance, True)


def find(position_m, radius_m: float, k: int = NEAREST_K) -> Neighbours:
    """Neighbours of every vehicle: all pairs for small or batched swarms, else the k nearest plus
    everything within radius_m. position_m (..., N, 2)."""
    n = position_m.shape[-2]
    if n <= ALL_PAIRS_MAX or position_m.ndim != 2:
        return all_pairs(position_m)
    tree = cKDTree(position_m)
    k = min(k, n - 1)
    while True:
        distance, index = tree.query(position_m, k=k + 1)       # the vehicle itself is among them
        if k == n - 1 or distance[:, -1].min() > radius_m:
            break
        k = min(2 * k, n - 1)
    offset = position_m[index] - position_m[:, None, :]
    distance = np.hypot(offset[..., 0], offset[..., 1])
    distance[index == np.arange(n)[:, None]] = np.inf
    return Neighbours(index, offset, distance, k == n - 1)
