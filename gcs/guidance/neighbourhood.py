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
    k = min(k, n - 1)
    index = _candidates(cKDTree(p, balanced_tree=False, compact_nodes=False), p, radius_m, k)
    pc, every = p.view(complex)[:, 0], np.arange(n)   # x + iy: one gather per candidate, same subtraction
    if index.shape[1] == k + 1:
        offset, distance = _measure(pc, index, every)
    else:                                      # only the widened rows pay for their extra columns
        offset, distance = np.zeros(index.shape + (2,)), np.full(index.shape, np.inf)
        offset[:, :k + 1], distance[:, :k + 1] = _measure(pc, index[:, :k + 1], every)
        wide = np.nonzero(index[:, k + 1] != NONE)[0]
        offset[wide, k + 1:], distance[wide, k + 1:] = _measure(pc, index[wide, k + 1:], wide)
    return Neighbours(index, offset, distance, index.shape[1] == n and not (index == NONE).any())


def nearest_few(near: Neighbours, k: int = NEAREST_K) -> Neighbours:
    """The first k + 1 candidates of each row. From the tree every row is its vehicles by distance
    (NONE after its end), so these are its nearest and a widened row stays out of the SAA's way;
    all pairs come back whole."""
    if near.complete or near.index.shape[-1] <= k + 1:
        return near
    return Neighbours(near.index[..., :k + 1], near.offset_m[..., :k + 1, :], near.distance_m[..., :k + 1], False)


def _measure(pc, index, rows):
    """Offsets P_j − P_i (.., 2) and distances of candidates index (R, W) of rows (R,); pc = x + iy."""
    padded = index == NONE
    offset = np.take(pc, np.where(padded, rows[:, None], index)) - pc[rows, None]
    offset = offset.view(float).reshape(index.shape + (2,))
    distance = np.hypot(offset[..., 0], offset[..., 1])
    distance[padded | (index == rows[:, None])] = np.inf
    return offset, distance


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
        if a.shape[1] == width:
            return a
        return np.pad(a, [(0, 0), (0, width - a.shape[1])] + [(0, 0)] * (a.ndim - 2), constant_values=fill)

    index = np.stack([pad(r.index, NONE) for r in runs]).reshape(shape + (width,))
    offset = np.stack([pad(r.offset_m, 0.0) for r in runs]).reshape(shape + (width, 2))
    distance = np.stack([pad(r.distance_m, np.inf) for r in runs]).reshape(shape + (width,))
    return Neighbours(index, offset, distance, all(r.complete for r in runs) and width == shape[-1])
