"""Which vehicles each vehicle looks at: every other one in a small swarm, the nearest few in a large one.

The guidance only ever needs, per vehicle, its nearest neighbours (the two of the SAA) and the vehicles
close enough to collide (Eq. 11). Up to ``ALL_PAIRS_MAX`` vehicles every pair is kept; beyond, a k-d
tree gives each vehicle its k nearest, so a step costs O(N log N) instead of O(N²). Rows are exact:
nothing within ``radius_m`` is ever dropped. A row with more than k vehicles inside the radius (a dense
cluster) is widened alone, by querying the tree again for just those rows; the other rows are padded
with ``NONE`` at +inf, so the cost follows the rows that need it. Runs flown side by side get one tree
each, padded to the widest.
"""
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

ALL_PAIRS_MAX = 64
NEAREST_K = 12
NONE = -1      # padding slot (awareness.NONE): index NONE, offset 0, distance +inf


class Neighbours(NamedTuple):
    """Candidate j for each vehicle i: index (..., N, K), offset P_j − P_i (..., N, K, 2), distance
    (..., N, K) with +inf for i itself and for padding slots (index NONE, offset 0); ``complete`` is
    True when every row holds all N vehicles."""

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
    """Neighbours of every vehicle: all pairs for small swarms, else the k nearest plus everything
    within radius_m. position_m (..., N, 2)."""
    n = position_m.shape[-2]
    if n <= ALL_PAIRS_MAX:
        return all_pairs(position_m)
    if position_m.ndim > 2:
        return _stacked([find(p, radius_m, k) for p in position_m.reshape((-1,) + position_m.shape[-2:])],
                        position_m.shape[:-1])
    p = np.ascontiguousarray(position_m, dtype=float)
    index = _candidates(cKDTree(p, balanced_tree=False, compact_nodes=False), p, radius_m, min(k, n - 1))
    padded = index == NONE
    pc = p.view(complex)[:, 0]                     # x + iy: one gather per candidate, same subtraction
    offset = (np.take(pc, np.where(padded, np.arange(n)[:, None], index)) - pc[:, None]).view(float)
    offset = offset.reshape(index.shape + (2,))
    distance = np.hypot(offset[..., 0], offset[..., 1])
    distance[padded | (index == np.arange(n)[:, None])] = np.inf
    return Neighbours(index, offset, distance, index.shape[1] == n and not padded.any())


def _candidates(tree, p, radius_m: float, k: int) -> np.ndarray:
    """Per row, the tree's nearest (the vehicle itself among them) until one lies beyond radius_m or
    all are in: k + 1 for every row, twice as many again for only the rows still inside the radius.
    → index (N, W), W the widest row kept, NONE after a row's end."""
    n = len(p)
    distance, index = tree.query(p, k=k + 1)
    rows = np.nonzero(distance[:, -1] <= radius_m)[0]
    wider = []
    while rows.size:
        k = min(2 * k, n - 1)
        d, i = tree.query(p[rows], k=k + 1)
        done = (d[:, -1] > radius_m) | (k == n - 1)
        if done.any():
            wider.append((rows[done], d[done], i[done]))
        rows = rows[~done]
    if not wider:
        return index
    # Keep each row up to its first vehicle beyond the radius: the same rows as widening them all.
    width = max(min(i.shape[1], 1 + int((d <= radius_m).sum(axis=1).max())) for _, d, i in wider)
    out = np.full((n, max(width, index.shape[1])), NONE, dtype=index.dtype)
    out[:, :index.shape[1]] = index
    for r, d, i in wider:
        w = min(width, i.shape[1])
        out[r, :w] = np.where(np.arange(w) <= (d <= radius_m).sum(axis=1)[:, None], i[:, :w], NONE)
    return out


def _stacked(runs: list[Neighbours], shape) -> Neighbours:
    """One Neighbours over runs side by side (shape = leading axes + (N,)), padded to the widest."""
    width = max(r.index.shape[-1] for r in runs)

    def pad(a, fill):
        return np.pad(a, [(0, 0), (0, width - a.shape[1])] + [(0, 0)] * (a.ndim - 2), constant_values=fill)

    index = np.stack([pad(r.index, NONE) for r in runs]).reshape(shape + (width,))
    offset = np.stack([pad(r.offset_m, 0.0) for r in runs]).reshape(shape + (width, 2))
    distance = np.stack([pad(r.distance_m, np.inf) for r in runs]).reshape(shape + (width,))
    return Neighbours(index, offset, distance, all(r.complete for r in runs) and width == shape[-1])
